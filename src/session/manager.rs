//! What a session does, whichever door a request came in by (HTTP or Zenoh): create, decode and
//! detect frames on the bounded DSP pool, record, pair, solve, judge.
//!
//! The APIs only translate their wire formats to these calls and [`SessionError`] to their
//! error answers, so a session fed over Zenoh reads and solves the same over HTTP.

use crate::calib::{self, Pair, SolveOptions};
use crate::formats::npy::{NpyArray, NpyError, NpyReader};
use crate::lidar::{self, LidarConfig, LidarOutcome, PointCloud};
use crate::radar::config::Sampling;
use crate::radar::tag::{RegionMap, TagWorkspace};
use crate::radar::{Cube, RadarConfig, TagDetector, TagOutcome};
use crate::session::dwell::{Board, DwellCache, DwellRule, Merged};
pub use crate::session::error::ErrorCode;
use crate::session::events::{EventKind, Events, SessionEvent};
use crate::session::pairing::{self, Correspondence, Losses};
use crate::session::solve::SolveOverrides;
use crate::store::model::{
    Check, DetectionDetail, DetectionRecord, ExportConfig, Fence, FrameMeta, Lost, NewDetection,
    NewSession, Override, PairingConfig, RadarTags, Sensor, Session, SessionConfig, SolutionRecord,
    Tolerances, Verdict, WalkConfig,
};
use crate::store::{Store, StoreError};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use tokio::sync::Semaphore;

#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    #[error(transparent)]
    Store(#[from] StoreError),
    /// Data or options that cannot be used.
    #[error("{message}")]
    Unprocessable {
        code: ErrorCode,
        message: String,
        detail: Option<serde_json::Value>,
    },
    #[error("{0}")]
    NotFound(String),
    #[error("{0}")]
    Conflict(String),
    #[error("shutting down")]
    Unavailable,
    #[error("{0}")]
    Internal(String),
}

impl SessionError {
    /// The code both doors answer with: the one mapping of session and store errors.
    pub fn code(&self) -> ErrorCode {
        match self {
            SessionError::Store(e) => e.into(),
            SessionError::Unprocessable { code, .. } => *code,
            SessionError::NotFound(_) => ErrorCode::NotFound,
            SessionError::Conflict(_) => ErrorCode::Conflict,
            SessionError::Unavailable => ErrorCode::Unavailable,
            SessionError::Internal(_) => ErrorCode::Internal,
        }
    }

    pub fn unprocessable(code: ErrorCode, message: impl Into<String>) -> SessionError {
        SessionError::Unprocessable {
            code,
            message: message.into(),
            detail: None,
        }
    }
}

/// A session as a station asks for it.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateSession {
    /// A chosen id (1–64 of A–Z a–z 0–9 _ -), e.g. the vehicle's name on Zenoh; generated
    /// when absent. An id in use is a conflict.
    #[schema(min_length = 1, max_length = 64, pattern = "^[A-Za-z0-9_-]+$")]
    pub id: Option<String>,
    /// The calibration station; with tokens on, the caller's own.
    #[schema(min_length = 1, max_length = 128, pattern = "^[A-Za-z0-9_-]+$")]
    pub station: String,
    /// The vehicle being calibrated, e.g. its VIN.
    #[schema(max_length = 128)]
    pub vehicle: Option<String>,
    pub radar: RadarConfig,
    #[serde(default)]
    pub lidar: LidarConfig,
    #[serde(default)]
    pub solver: SolveOptions,
    #[serde(default)]
    pub pairing: PairingConfig,
    #[serde(default)]
    pub tolerances: Tolerances,
    #[serde(default)]
    pub export: ExportConfig,
    /// A tag walked through the view: pair uploads by their timestamps, not by positions or
    /// stillness.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walk: Option<WalkConfig>,
    /// Another session of the same station whose latest solution self-calibrated the radar's
    /// array: its `array.rx_calibration` becomes this session's `radar.rx_calibration`, so a
    /// radar calibrated once keeps its calibration in later sessions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(min_length = 1, max_length = 64, pattern = "^[A-Za-z0-9_-]+$")]
    pub rx_calibration_from: Option<String>,
}

/// Where and when an upload was taken, and the client's retry key.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UploadMeta {
    pub position: Option<i64>,
    pub timestamp_s: Option<f64>,
    pub idempotency_key: Option<String>,
    /// The station lease the write needs (Zenoh ingest, where replicas split the stations).
    pub fence: Option<Fence>,
    /// When it reached the service, if it waited in a queue before this call (else now).
    pub received_at_s: Option<f64>,
}

impl CreateSession {
    /// A session of `station` on `radar`, every other setting at its default.
    pub fn new(station: impl Into<String>, radar: RadarConfig) -> CreateSession {
        let SessionConfig {
            radar,
            lidar,
            solver,
            pairing,
            tolerances,
            export,
            walk,
        } = SessionConfig::new(radar);
        CreateSession {
            id: None,
            station: station.into(),
            vehicle: None,
            radar,
            lidar,
            solver,
            pairing,
            tolerances,
            export,
            walk,
            rx_calibration_from: None,
        }
    }
}

/// A stored solution as the APIs answer it.
#[derive(Debug, Clone, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SolutionView {
    #[serde(flatten)]
    pub solution: calib::Solution,
    /// The positions (correspondence numbers) the solve used, in pair order.
    pub positions: Vec<i64>,
    /// Each pair's tag, beside `positions` (all 0 with one tag).
    #[serde(default)]
    pub tags: Vec<usize>,
    /// A walked session's pairing by time: the clock offset used, the pairs the times gave
    /// and those its fit kept (`positions` is then empty).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walk: Option<calib::walk::WalkSolution>,
    pub verdict: Verdict,
    pub tolerances: Tolerances,
    pub solution_id: i64,
    /// Unix time (s).
    pub created_at_s: f64,
}

impl SolutionView {
    /// What the exports carry, in the session's frames unless `frames` names others
    /// (parent, child).
    pub fn pose(
        &self,
        session: &Session,
        frames: (Option<&str>, Option<&str>),
    ) -> Result<crate::session::export::Pose, SessionError> {
        let e = &session.config.export;
        let parent = frames.0.unwrap_or(&e.parent_frame);
        let child = frames.1.unwrap_or(&e.child_frame);
        for (name, f) in [("parent", parent), ("child", child)] {
            crate::store::model::valid_frame(f).map_err(|m| {
                SessionError::unprocessable(ErrorCode::MalformedRequest, format!("`{name}`: {m}"))
            })?;
        }
        if parent == child {
            return Err(SessionError::unprocessable(
                ErrorCode::MalformedRequest,
                "`parent` and `child` must differ",
            ));
        }
        Ok(crate::session::export::Pose {
            session: session.id.clone(),
            solution_id: self.solution_id,
            parent: parent.to_string(),
            child: child.to_string(),
            x_m: self.solution.x_m,
            y_m: self.solution.y_m,
            z_m: e.child_z_m,
            yaw_rad: self.solution.yaw_rad,
            rmse_m: self.solution.rmse_m,
            pass: self.verdict.pass,
            failed: self
                .verdict
                .checks
                .iter()
                .filter(|c| !c.pass)
                .map(|c| c.name.clone())
                .collect(),
            rx_calibration: self.solution.array.as_ref().map(|a| {
                crate::session::export::RxCalibrationExport {
                    receivers: a.rx_calibration.clone(),
                    sigma: a.rx_calibration_sigma.clone(),
                    model: match a.chosen {
                        calib::array::ArrayModel::Full => "full",
                        calib::array::ArrayModel::Nonlinear => "nonlinear",
                    },
                }
            }),
        })
    }

    pub fn from_record(r: &SolutionRecord) -> Result<SolutionView, SessionError> {
        let mut v = r.solution.clone();
        v["solution_id"] = serde_json::json!(r.id);
        v["created_at_s"] = serde_json::json!(r.created_at_s);
        serde_json::from_value(v).map_err(|e| {
            SessionError::Internal(format!("stored solution {} is unreadable: {e}", r.id))
        })
    }
}

/// What is stored of a solve (the id and time come from the store).
#[derive(Serialize)]
struct StoredSolution<'a> {
    #[serde(flatten)]
    solution: &'a calib::Solution,
    positions: &'a [i64],
    tags: &'a [usize],
    #[serde(skip_serializing_if = "Option::is_none")]
    walk: Option<&'a calib::walk::WalkSolution>,
    verdict: &'a Verdict,
    tolerances: &'a Tolerances,
}

pub struct Manager {
    store: Arc<dyn Store>,
    /// Bounds concurrent detections and solves to the DSP threads.
    dsp: Semaphore,
    /// Detectors (FFT plans, windows) built once per session, with their workspaces.
    detectors: Mutex<HashMap<String, Arc<DetectorSlot>>>,
    dsp_threads: usize,
    dwell: Arc<DwellCache>,
    events: Events,
}

/// A session's detector and the workspaces of the DSP workers that ran it: a worker takes one
/// (or makes the first), detects, and puts it back, so a frame allocates nothing and there are
/// never more workspaces than DSP threads.
pub struct DetectorSlot {
    pub detector: TagDetector,
    spare: Mutex<Vec<TagWorkspace>>,
    keep: usize,
}

impl DetectorSlot {
    /// Runs `f` with a spare workspace (or a new one), and keeps the workspace for the next.
    fn with_workspace<T>(&self, f: impl FnOnce(&TagDetector, &mut TagWorkspace) -> T) -> T {
        let taken = self.spare.lock().ok().and_then(|mut v| v.pop());
        let mut ws = taken.unwrap_or_else(|| self.detector.workspace());
        let out = f(&self.detector, &mut ws);
        if let Ok(mut v) = self.spare.lock()
            && v.len() < self.keep
        {
            v.push(ws);
        }
        out
    }

    /// The first tag's outcome and its dashboard map.
    fn detect(
        &self,
        cube: &Cube,
    ) -> Result<(TagOutcome, RegionMap), crate::radar::cube::CubeError> {
        self.with_workspace(|d, ws| {
            let o = d.detect(cube, ws)?;
            let map = d.region_map(ws, 0, &o);
            Ok((o, map))
        })
    }

    /// Every configured tag's outcome, in the config's order, and each one's map.
    fn detect_all(
        &self,
        cube: &Cube,
    ) -> Result<(Vec<TagOutcome>, Vec<RegionMap>), crate::radar::cube::CubeError> {
        self.with_workspace(|d, ws| {
            let all = d.detect_all(cube, ws)?;
            let maps = all
                .iter()
                .enumerate()
                .map(|(t, o)| d.region_map(ws, t, o))
                .collect();
            Ok((all, maps))
        })
    }
}

impl Manager {
    /// The store, for what holds it beside the manager (the Zenoh door's station leases).
    pub fn store(&self) -> Arc<dyn Store> {
        self.store.clone()
    }

    /// A stored session as it is.
    pub async fn session(&self, id: &str) -> Result<Session, SessionError> {
        Ok(self.store.get_session(id).await?)
    }

    /// Whether the store answers (readiness).
    pub async fn ping(&self) -> Result<(), SessionError> {
        Ok(self.store.ping().await?)
    }

    pub fn new(store: Arc<dyn Store>, dsp_threads: usize) -> Manager {
        Manager {
            store,
            dsp: Semaphore::new(dsp_threads.max(1)),
            detectors: Mutex::new(HashMap::new()),
            dsp_threads: dsp_threads.max(1),
            dwell: Arc::new(DwellCache::default()),
            events: Events::default(),
        }
    }

    /// Change notices of every session (filter by `session_id`).
    pub fn subscribe(&self) -> tokio::sync::broadcast::Receiver<SessionEvent> {
        self.events.subscribe()
    }

    /// Flips when the service stops, to end live streams (see [`Events::closing`]).
    pub fn closing(&self) -> tokio::sync::watch::Receiver<bool> {
        self.events.closing()
    }

    /// Ends live streams: called as the service stops accepting connections.
    pub fn end_streams(&self) {
        self.events.close();
    }

    /// Live event streams open now.
    pub fn watchers(&self) -> usize {
        self.events.watchers()
    }

    fn notify(&self, session: &Session, kind: EventKind, record: Option<&DetectionRecord>) {
        self.events.publish(SessionEvent {
            session_id: session.id.clone(),
            kind,
            detection_id: record.map(|r| r.id),
            sensor: record.map(|r| r.sensor),
        });
    }

    /// Stops handing out DSP threads: waiting work answers `Unavailable`.
    pub fn close(&self) {
        self.dsp.close();
    }

    /// Runs DSP on the blocking pool, at most as many at once as there are DSP threads.
    pub async fn run_dsp<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, SessionError> {
        let queued = crate::telemetry::Gauge::queued();
        let _permit = self
            .dsp
            .acquire()
            .await
            .map_err(|_| SessionError::Unavailable)?;
        drop(queued);
        let _running = crate::telemetry::Gauge::running();
        tokio::task::spawn_blocking(f)
            .await
            .map_err(|e| SessionError::Internal(format!("DSP task failed: {e}")))
    }

    pub async fn create(&self, req: CreateSession) -> Result<Session, SessionError> {
        if !valid_station(&req.station) {
            return Err(SessionError::unprocessable(
                ErrorCode::InvalidBody,
                "`station` must be 1–128 characters of A–Z, a–z, 0–9, `_` and `-`",
            ));
        }
        if req
            .vehicle
            .as_ref()
            .is_some_and(|v| v.chars().count() > 128)
        {
            return Err(SessionError::unprocessable(
                ErrorCode::InvalidBody,
                "`vehicle` must be at most 128 characters",
            ));
        }
        if let Some(id) = &req.id
            && !valid_name(id)
        {
            return Err(SessionError::unprocessable(
                ErrorCode::InvalidBody,
                "`id` must be 1–64 characters of A–Z, a–z, 0–9, `_` and `-`",
            ));
        }
        let invalid = |e: String| SessionError::unprocessable(ErrorCode::InvalidConfig, e);
        let mut req = req;
        if let Some(from) = req.rx_calibration_from.take() {
            req.radar.rx_calibration = Some(self.array_calibration_of(&from, &req.station).await?);
        }
        if req.radar.tags.len() > calib::associate::MAX_TAGS {
            return Err(invalid(format!(
                "radar config: `tags` holds {} tags; a session tells at most {} apart by their \
                 distances (`caltag detect radar` finds up to {})",
                req.radar.tags.len(),
                calib::associate::MAX_TAGS,
                crate::radar::config::MAX_TAGS
            )));
        }
        req.radar.validate().map_err(|e| invalid(e.to_string()))?;
        req.lidar.validate().map_err(invalid)?;
        req.pairing.validate().map_err(invalid)?;
        req.solver
            .validate()
            .map_err(|e| invalid(format!("solver.{e}")))?;
        req.tolerances.validate().map_err(invalid)?;
        req.export.validate().map_err(invalid)?;
        if let Some(w) = &req.walk {
            w.validate().map_err(invalid)?;
            if req.radar.processing.max_radial_speed_mps <= 0.0 {
                return Err(invalid(
                    "walk: radar.processing.max_radial_speed_mps must allow the walking speed \
                     (e.g. 1.5 m/s): a still-tag search mistakes a walked tag's range by its \
                     Doppler"
                        .into(),
                ));
            }
            if req.radar.tags.len() > 1 {
                return Err(invalid(
                    "walk: one tag is walked at a time (`tags` holds several)".into(),
                ));
            }
        }
        let new = NewSession {
            id: req.id,
            station: req.station,
            vehicle: req.vehicle,
            config: SessionConfig {
                radar: req.radar,
                lidar: req.lidar,
                solver: req.solver,
                pairing: req.pairing,
                tolerances: req.tolerances,
                export: req.export,
                walk: req.walk,
            },
        };
        Ok(self.store.create_session(new).await?)
    }

    /// The receiver calibration session `from`'s latest solution estimated, for a new session
    /// of `station`; another station's session is answered as missing.
    async fn array_calibration_of(
        &self,
        from: &str,
        station: &str,
    ) -> Result<Vec<crate::radar::config::RxCalibration>, SessionError> {
        let bad = |m: String| {
            SessionError::unprocessable(ErrorCode::InvalidBody, format!("rx_calibration_from: {m}"))
        };
        let missing = || bad(format!("no session `{from}` of station `{station}`"));
        if !valid_name(from) {
            return Err(missing());
        }
        let source = match self.store.get_session(from).await {
            Ok(s) => s,
            Err(StoreError::SessionNotFound(_)) => return Err(missing()),
            Err(e) => return Err(e.into()),
        };
        if source.station != station {
            return Err(missing());
        }
        let solution = self
            .store
            .latest_solution(from)
            .await?
            .ok_or_else(|| bad(format!("session `{from}` has no solution")))?;
        let cal = solution.solution["array"]["rx_calibration"].clone();
        if cal.is_null() {
            return Err(bad(format!(
                "session `{from}`'s latest solution has no array self-calibration (solve with calibrate_array)"
            )));
        }
        serde_json::from_value(cal).map_err(|e| {
            SessionError::Internal(format!("session `{from}`'s stored calibration: {e}"))
        })
    }

    pub async fn get(&self, id: &str) -> Result<Session, SessionError> {
        Ok(self.store.get_session(id).await?)
    }

    pub async fn delete(&self, id: &str) -> Result<(), SessionError> {
        self.store.delete_session(id).await?;
        if let Ok(mut c) = self.detectors.lock() {
            c.remove(id);
        }
        self.dwell.forget(id);
        Ok(())
    }

    /// The session's detector, built on the DSP pool the first time (its cost is bounded by
    /// the config's validation), never under the cache's lock.
    async fn tag_detector(&self, session: &Session) -> Result<Arc<DetectorSlot>, SessionError> {
        let poisoned = || SessionError::Internal("detector cache poisoned".into());
        if let Some(d) = self
            .detectors
            .lock()
            .map_err(|_| poisoned())?
            .get(&session.id)
        {
            return Ok(d.clone());
        }
        let config = session.config.radar.clone();
        let detector = self
            .run_dsp(move || TagDetector::new(&config))
            .await?
            .map_err(|e| SessionError::unprocessable(ErrorCode::InvalidConfig, e.to_string()))?;
        let d = Arc::new(DetectorSlot {
            detector,
            spare: Mutex::new(Vec::new()),
            keep: self.dsp_threads,
        });
        let mut cache = self.detectors.lock().map_err(|_| poisoned())?;
        // Bounded: a station works on a handful of sessions at a time.
        if cache.len() >= 256 {
            cache.clear();
        }
        Ok(cache.entry(session.id.clone()).or_insert(d).clone())
    }

    /// Detects the tag in a decoded frame and records the outcome, found or not.
    pub async fn record_radar(
        &self,
        session: &Session,
        array: NpyArray,
        frame: FrameMeta,
        meta: &UploadMeta,
    ) -> Result<DetectionRecord, SessionError> {
        check_timestamp(meta.timestamp_s)?;
        let cube = Cube::from_npy(array, &session.config.radar)
            .map_err(|e| SessionError::unprocessable(ErrorCode::InvalidFrame, e.to_string()))?;
        let det = self.tag_detector(session).await?;
        let several = session.config.radar.tags.len() > 1;
        let invalid = |e: crate::radar::cube::CubeError| {
            SessionError::unprocessable(ErrorCode::InvalidFrame, e.to_string())
        };
        let maps_json = |maps: &[RegionMap]| serde_json::to_string(maps).ok();
        let (xy, detail, maps) = if several {
            let (tags, maps) = self
                .run_dsp(move || det.detect_all(&cube).map(|(t, m)| (t, maps_json(&m))))
                .await?
                .map_err(invalid)?;
            (None, DetectionDetail::RadarTags(RadarTags { tags }), maps)
        } else {
            let (outcome, maps) = self
                .run_dsp(move || det.detect(&cube).map(|(o, m)| (o, maps_json(&[m]))))
                .await?
                .map_err(invalid)?;
            let xy = match &outcome {
                TagOutcome::Found(d) => Some([d.x_m, d.y_m]),
                TagOutcome::NotFound(_) => None,
            };
            (xy, DetectionDetail::Radar(outcome), maps)
        };
        let mut new = new_detection(session, Sensor::Radar, meta, xy, detail, frame.clone());
        new.region_maps = maps;
        self.record(session, new, frame, meta).await
    }

    /// Detects the fiducial in a decoded scan merged with the earlier scans of its dwell (see
    /// [`DwellCache`]) and records the outcome, found or not.
    pub async fn record_lidar(
        &self,
        session: &Session,
        cloud: PointCloud,
        frame: FrameMeta,
        meta: &UploadMeta,
    ) -> Result<DetectionRecord, SessionError> {
        check_timestamp(meta.timestamp_s)?;
        let cfg = session.config.lidar.clone();
        // A walked board moves from scan to scan: each is detected alone.
        let rule = DwellRule {
            scans: if session.config.walk.is_some() {
                1
            } else {
                session.config.pairing.lidar_merge_scans
            },
            window_s: session.config.pairing.lidar_merge_window_s,
        };
        let t_s = meta
            .timestamp_s
            .or(meta.received_at_s)
            .unwrap_or_else(crate::store::now_s);
        let (dwell, id) = (self.dwell.clone(), session.id.clone());
        let (position, key) = (meta.position, meta.idempotency_key.clone());
        if session.config.radar.tags.len() > 1 {
            let detail = self
                .run_dsp(move || {
                    let n = cloud.points.len();
                    let Merged { cloud: merged, .. } =
                        dwell.merge(&id, cloud, position, t_s, key.as_deref(), rule);
                    boards_of_dwell(&dwell, &id, &merged, n, &cfg)
                })
                .await?;
            let new = new_detection(session, Sensor::Lidar, meta, None, detail, frame.clone());
            return self.record(session, new, frame, meta).await;
        }
        let outcome = self
            .run_dsp(move || {
                let n = cloud.points.len();
                let Merged {
                    cloud: merged,
                    scenery,
                } = dwell.merge(&id, cloud, position, t_s, key.as_deref(), rule);
                let mut outcome = lidar::detect_with_scenery(&merged, &cfg, Some(&scenery));
                let size = cfg.fiducial_size_m;
                // The merge ends with this scan's points, as they came.
                let newest = &merged.points[merged.points.len() - n..];
                if let LidarOutcome::Found(board) = &outcome
                    && merged.scans > 1
                    && !Board::of(board, size).still_there(newest)
                {
                    let scenery = dwell.restart(&id);
                    let alone = PointCloud {
                        points: newest.to_vec(),
                        scans: 1,
                        ..PointCloud::default()
                    };
                    outcome = lidar::detect_with_scenery(&alone, &cfg, Some(&scenery));
                }
                let board = match &outcome {
                    LidarOutcome::Found(d) => Some(Board::of(d, size)),
                    LidarOutcome::NotFound(_) => None,
                };
                dwell.found(&id, board);
                outcome
            })
            .await?;
        let xy = match &outcome {
            LidarOutcome::Found(d) => Some([d.x_m, d.y_m]),
            LidarOutcome::NotFound(_) => None,
        };
        let new = new_detection(
            session,
            Sensor::Lidar,
            meta,
            xy,
            DetectionDetail::Lidar(outcome),
            frame.clone(),
        );
        self.record(session, new, frame, meta).await
    }

    /// Stores a detection. A retry with a used idempotency key returns the first record; the
    /// same key on a different upload is a conflict.
    async fn record(
        &self,
        session: &Session,
        new: NewDetection,
        frame: FrameMeta,
        meta: &UploadMeta,
    ) -> Result<DetectionRecord, SessionError> {
        let sensor = new.sensor;
        let record = self.store.add_detection(new).await?;
        self.notify(session, EventKind::Detection, Some(&record));
        let outcome = record.detail.reason().unwrap_or("found");
        crate::telemetry::detection(sensor.as_str(), outcome);
        if let Some(key) = &meta.idempotency_key
            && (record.sensor != sensor
                || record.position != meta.position
                || record.timestamp_s != meta.timestamp_s
                || record.frame != frame)
        {
            return Err(SessionError::Conflict(format!(
                "Idempotency-Key `{key}` was used for a different upload (detection {})",
                record.id
            )));
        }
        Ok(record)
    }

    /// Records a sample that arrived but was dropped before detection, so that pairing can
    /// tell which position lost it. Stored under `lost:` + its key: the same sample lost
    /// twice is one loss, and the sample itself can still be stored under its key.
    pub async fn record_lost(
        &self,
        session: &Session,
        sensor: Sensor,
        meta: &UploadMeta,
    ) -> Result<DetectionRecord, SessionError> {
        check_timestamp(meta.timestamp_s)?;
        let key = meta.idempotency_key.clone();
        let detail = DetectionDetail::Lost(Lost::queue_full(key.clone()));
        let record = self
            .store
            .add_detection(NewDetection {
                idempotency_key: key.map(|k| format!("lost:{k}")),
                ..new_detection(session, sensor, meta, None, detail, FrameMeta::default())
            })
            .await?;
        self.notify(session, EventKind::Detection, Some(&record));
        Ok(record)
    }

    /// A radar detection's dashboard maps (JSON array, one per tag), if it kept them.
    pub async fn region_maps(
        &self,
        session: &Session,
        detection_id: i64,
    ) -> Result<Option<String>, SessionError> {
        Ok(self.store.region_maps(&session.id, detection_id).await?)
    }

    pub async fn detections(
        &self,
        session: &Session,
        sensor: Option<Sensor>,
    ) -> Result<Vec<DetectionRecord>, SessionError> {
        let mut all = self.store.list_detections(&session.id).await?;
        if let Some(sensor) = sensor {
            all.retain(|d| d.sensor == sensor);
        }
        Ok(all)
    }

    /// Correspondences as pairing makes them now.
    pub async fn correspondences(
        &self,
        session: &Session,
    ) -> Result<Vec<Correspondence>, SessionError> {
        Ok(self.pairing(session).await?.0)
    }

    /// Correspondences and the samples lost on the way to them.
    pub async fn pairing(
        &self,
        session: &Session,
    ) -> Result<(Vec<Correspondence>, Losses), SessionError> {
        let detections = self.store.list_detections(&session.id).await?;
        let overrides = self.store.list_overrides(&session.id).await?;
        Ok(pairing::pair(
            &detections,
            &overrides,
            &session.config.pairing,
            session.config.radar.tags.len(),
        ))
    }

    /// Tag `tag`'s correspondence at position `k`.
    pub async fn correspondence(
        &self,
        session: &Session,
        k: i64,
        tag: usize,
    ) -> Result<Correspondence, SessionError> {
        self.correspondences(session)
            .await?
            .into_iter()
            .find(|c| c.position == k && c.tag == tag)
            .ok_or_else(|| {
                SessionError::NotFound(if tag == 0 {
                    format!("no correspondence at position {k}")
                } else {
                    format!("no correspondence of tag {tag} at position {k}")
                })
            })
    }

    /// Excludes (or re-includes) a position's tag, or drops it; it must exist now.
    pub async fn set_override(
        &self,
        session: &Session,
        k: i64,
        tag: usize,
        state: Option<Override>,
    ) -> Result<(), SessionError> {
        let c = self.correspondence(session, k, tag).await?;
        let key = c.override_key();
        if key != k {
            // A key stored under the number alone would follow the number, not the stop.
            self.store.set_override(&session.id, k, tag, None).await?;
        }
        self.store
            .set_override(&session.id, key, tag, state)
            .await?;
        self.notify(session, EventKind::Correspondence, None);
        Ok(())
    }

    /// Solves with the session's options and tolerances changed by `overrides`, judges, stores.
    pub async fn solve(
        &self,
        session: &Session,
        overrides: &SolveOverrides,
    ) -> Result<SolutionView, SessionError> {
        let (opts, tolerances) = overrides
            .apply(&session.config.solver, &session.config.tolerances)
            .map_err(|e| SessionError::unprocessable(ErrorCode::InvalidBody, e))?;
        if let Some(walk) = &session.config.walk {
            return self.solve_walk(session, walk, opts, tolerances).await;
        }
        let (corr, losses) = self.pairing(session).await?;
        let usable: Vec<&Correspondence> = corr.iter().filter(|c| c.usable().is_some()).collect();
        let positions: Vec<i64> = usable.iter().map(|c| c.position).collect();
        let tags: Vec<usize> = usable.iter().map(|c| c.tag).collect();
        let pairs: Vec<Pair> = usable
            .iter()
            .filter_map(|c| c.usable())
            .map(|(radar, lidar)| Pair { radar, lidar })
            .collect();
        let array_pairs = if opts.calibrate_array {
            let mut out = Vec::with_capacity(pairs.len());
            for (c, pair) in usable.iter().zip(&pairs) {
                let response = c
                    .radar
                    .as_ref()
                    .and_then(|r| r.array_response.clone())
                    .ok_or_else(|| {
                        SessionError::unprocessable(
                            ErrorCode::DegeneratePairs,
                            format!(
                                "position {}: its radar detections carry no array response \
                                 (stored before array self-calibration existed); upload its \
                                 frames again or solve without calibrate_array",
                                c.position
                            ),
                        )
                    })?;
                out.push(calib::array::ArrayPair {
                    pair: *pair,
                    response,
                });
            }
            Some(out)
        } else {
            None
        };
        let factory = session.config.radar.rx_calibration.clone();
        let usable = positions.len();
        let solution = self
            .run_dsp(move || match array_pairs {
                Some(ap) => calib::solve_with_array(&ap, factory.as_deref(), &opts),
                None => calib::solve(&pairs, &opts),
            })
            .await?
            .map_err(|e| SessionError::Unprocessable {
                code: ErrorCode::DegeneratePairs,
                message: e.to_string(),
                detail: Some(
                    serde_json::json!({"usable_positions": usable, "positions": corr.len()}),
                ),
            })?;
        // Positions whose data was lost in transit fail the verdict: solving on the others alone
        // would pass a calibration the station never completed.
        let lost = losses.positions_lost();
        let verdict = tolerances.judge(&solution).with(Check {
            name: "positions_lost".into(),
            value: Some(lost as f64),
            limit: tolerances.max_positions_lost as f64,
            pass: lost <= tolerances.max_positions_lost,
        });
        let value = serde_json::to_value(StoredSolution {
            solution: &solution,
            positions: &positions,
            tags: &tags,
            verdict: &verdict,
            tolerances: &tolerances,
            walk: None,
        })
        .map_err(|e| SessionError::Internal(e.to_string()))?;
        let record = self.store.add_solution(&session.id, value).await?;
        self.notify(session, EventKind::Solution, None);
        SolutionView::from_record(&record)
    }

    /// A walked session's solve: every radar frame with a timestamp paired with the LiDAR's
    /// board track at its time (`calib::walk`, the clock offset stated or estimated), the pairs
    /// the walk's fit kept solved as any session's (RANSAC, protocol, covariance), judged.
    async fn solve_walk(
        &self,
        session: &Session,
        walk: &WalkConfig,
        opts: SolveOptions,
        tolerances: Tolerances,
    ) -> Result<SolutionView, SessionError> {
        let detections = self.store.list_detections(&session.id).await?;
        let (mut radar, mut lidar) = (Vec::new(), Vec::new());
        let mut unstamped = [0usize; 2];
        for d in detections.iter().filter(|d| !d.lost()) {
            let Some(seen) = d.detail.sightings().into_iter().next() else {
                continue;
            };
            let Some(t) = d.timestamp_s else {
                unstamped[usize::from(d.sensor == Sensor::Lidar)] += 1;
                continue;
            };
            match d.sensor {
                Sensor::Radar => radar.push(calib::walk::Timed {
                    t_s: t,
                    xy_m: seen.xy_m,
                }),
                Sensor::Lidar => lidar.push(calib::walk::Timed {
                    t_s: calib::walk::board_time_s(t, seen.xy_m, walk.scan_period_s),
                    xy_m: seen.xy_m,
                }),
            }
        }
        let degenerate = |message: String| SessionError::Unprocessable {
            code: ErrorCode::DegeneratePairs,
            message,
            detail: Some(serde_json::json!({
                "radar_unstamped": unstamped[0],
                "lidar_unstamped": unstamped[1],
            })),
        };
        if unstamped != [0, 0] {
            return Err(degenerate(format!(
                "a walk pairs uploads by their `timestamp`: {} radar and {} LiDAR detections have none",
                unstamped[0], unstamped[1]
            )));
        }
        let options = walk.options.clone();
        let (summary, pairs) = self
            .run_dsp(move || calib::walk::walk_pairs(&radar, &lidar, &options))
            .await?
            .map_err(|e| degenerate(format!("walk: {e}")))?;
        let solution = self
            .run_dsp(move || calib::solve(&pairs, &opts))
            .await?
            .map_err(|e| degenerate(e.to_string()))?;
        let verdict = tolerances.judge(&solution);
        let value = serde_json::to_value(StoredSolution {
            solution: &solution,
            positions: &[],
            tags: &[],
            verdict: &verdict,
            tolerances: &tolerances,
            walk: Some(&summary),
        })
        .map_err(|e| SessionError::Internal(e.to_string()))?;
        let record = self.store.add_solution(&session.id, value).await?;
        self.notify(session, EventKind::Solution, None);
        SolutionView::from_record(&record)
    }

    pub async fn latest_solution(
        &self,
        session: &Session,
    ) -> Result<Option<SolutionView>, SessionError> {
        self.store
            .latest_solution(&session.id)
            .await?
            .map(|r| SolutionView::from_record(&r))
            .transpose()
    }
}

/// Every board a dwell's merged cloud shows; when one of them is no longer in the newest scan
/// (a tag carried away), the dwell restarts from that scan alone. Without scenery: the boards
/// of the other tags stand still through every dwell, and the scenery would learn them.
fn boards_of_dwell(
    dwell: &DwellCache,
    id: &str,
    merged: &PointCloud,
    newest_points: usize,
    cfg: &LidarConfig,
) -> DetectionDetail {
    let size = cfg.fiducial_size_m;
    let newest = &merged.points[merged.points.len() - newest_points..];
    let mut found = lidar::detect_boards(merged, cfg, None);
    if merged.scans > 1
        && let Ok(boards) = &found
        && !boards
            .iter()
            .all(|b| Board::of(b, size).still_there(newest))
    {
        dwell.restart(id);
        let alone = PointCloud {
            points: newest.to_vec(),
            scans: 1,
            ..PointCloud::default()
        };
        found = lidar::detect_boards(&alone, cfg, None);
    }
    match found {
        Ok(boards) => {
            dwell.found(id, boards.first().map(|b| Board::of(b, size)));
            DetectionDetail::LidarBoards(crate::store::model::LidarBoards { boards })
        }
        Err(n) => {
            dwell.found(id, None);
            DetectionDetail::Lidar(LidarOutcome::NotFound(n))
        }
    }
}

fn new_detection(
    session: &Session,
    sensor: Sensor,
    meta: &UploadMeta,
    xy_m: Option<[f64; 2]>,
    detail: DetectionDetail,
    frame: FrameMeta,
) -> NewDetection {
    NewDetection {
        session_id: session.id.clone(),
        sensor,
        position: meta.position,
        timestamp_s: meta.timestamp_s,
        xy_m,
        detail,
        frame,
        idempotency_key: meta.idempotency_key.clone(),
        received_at_s: meta.received_at_s,
        fence: meta.fence.clone(),
        region_maps: None,
    }
}

/// A name fit for a key-expression segment and a URL path segment.
/// A station name: 1–128 of the id alphabet, so it is one Zenoh key segment and one log word.
pub fn valid_station(s: &str) -> bool {
    (1..=128).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

pub fn valid_name(s: &str) -> bool {
    (1..=64).contains(&s.len())
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-')
}

/// An upload's capture time, however it came (a query parameter, an attachment): HTTP checks it
/// before reading the body, the manager again for every door.
pub fn check_timestamp(timestamp_s: Option<f64>) -> Result<(), SessionError> {
    match timestamp_s {
        Some(t) if !t.is_finite() => Err(SessionError::unprocessable(
            ErrorCode::MalformedRequest,
            "`timestamp` must be a finite number of seconds",
        )),
        _ => Ok(()),
    }
}

/// A raw little-endian radar frame shaped by the session's config; `dtype` defaults to int16
/// for real sampling and complex64 for complex.
pub fn raw_cube(
    bytes: &[u8],
    session: &Session,
    dtype: Option<&str>,
) -> Result<NpyArray, SessionError> {
    let mut r = raw_reader(session, dtype)?;
    r.push(bytes).map_err(raw_error)?;
    r.finish().map_err(raw_error)
}

/// The streaming decoder of a raw frame for this session (see [`raw_cube`]).
pub fn raw_reader(session: &Session, dtype: Option<&str>) -> Result<NpyReader, SessionError> {
    let c = &session.config.radar;
    let shape = c.cube_shape().to_vec();
    let default = if c.sampling == Sampling::Real {
        "int16"
    } else {
        "complex64"
    };
    let dtype = dtype.unwrap_or(default);
    if !["int16", "float32", "float64", "complex64"].contains(&dtype) {
        return Err(SessionError::unprocessable(
            ErrorCode::UnsupportedDtype,
            format!("dtype `{dtype}` (int16, float32, float64, complex64)"),
        ));
    }
    NpyReader::raw(shape, dtype, Default::default()).map_err(raw_error)
}

/// A raw frame's decoding error as both doors answer it.
pub fn raw_error(e: NpyError) -> SessionError {
    match e {
        NpyError::LengthMismatch {
            shape,
            dtype,
            expected,
            actual,
        } => SessionError::unprocessable(
            ErrorCode::ShapeMismatch,
            format!("{actual} bytes, but {shape:?} of {dtype} needs {expected}"),
        ),
        other => SessionError::unprocessable(ErrorCode::InvalidFrame, other.to_string()),
    }
}

#[cfg(test)]
#[path = "manager_flows.rs"]
mod flows;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::npy::NpyData;
    use crate::store::model::Check;

    /// A session on the paper's radar cut to a 2 × 4 × 8 cube, so a raw frame is 64 samples.
    fn session() -> Session {
        let mut radar = RadarConfig::paper();
        (
            radar.rx_antennas,
            radar.chirps_per_frame,
            radar.samples_per_chirp,
        ) = (2, 4, 8);
        Session {
            id: "s1".into(),
            station: "bay-1".into(),
            vehicle: None,
            config: SessionConfig::new(radar),
            created_at_s: 0.0,
        }
    }

    fn code_of<T: std::fmt::Debug>(r: Result<T, SessionError>) -> (ErrorCode, String) {
        let e = r.unwrap_err();
        (e.code(), e.to_string())
    }

    #[test]
    fn names_are_one_key_segment_of_the_id_alphabet() {
        for ok in ["a", "bay_7-B", &"s".repeat(64)] {
            assert!(valid_name(ok) && valid_station(ok), "{ok}");
        }
        assert!(valid_station(&"s".repeat(128)) && !valid_name(&"s".repeat(65)));
        assert!(!valid_station(&"s".repeat(129)));
        // Zenoh's separators and wildcards, a URL's, whitespace, and letters beyond ASCII.
        for bad in ["", "bay/1", "bay*", "bay$1", "bay 1", "bay?x", "bäy"] {
            assert!(!valid_name(bad) && !valid_station(bad), "{bad}");
        }
    }

    #[test]
    fn a_capture_time_is_a_finite_number_of_seconds_or_absent() {
        assert!(check_timestamp(None).is_ok() && check_timestamp(Some(-3.5)).is_ok());
        for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let (code, m) = code_of(check_timestamp(Some(t)));
            assert_eq!(code, ErrorCode::MalformedRequest);
            assert!(m.contains("`timestamp`"), "{m}");
        }
    }

    #[test]
    fn a_raw_frame_takes_the_sampling_s_dtype_unless_told_and_names_a_wrong_length() {
        let mut s = session();
        let int16: Vec<u8> = (0..64i16).flat_map(|v| (v - 32).to_le_bytes()).collect();
        let a = raw_cube(&int16, &s, None).unwrap();
        assert_eq!(a.shape, [2, 4, 8]);
        assert!(matches!(&a.data, NpyData::I16(v) if v[0] == -32 && v[63] == 31));
        // The same bytes read as float32 are half the samples a frame needs.
        let (code, m) = code_of(raw_cube(&int16, &s, Some("float32")));
        assert_eq!(code, ErrorCode::ShapeMismatch);
        assert!(m.contains("128 bytes") && m.contains("256"), "{m}");
        s.config.radar.sampling = Sampling::Complex;
        let c64: Vec<u8> = (0..128).flat_map(|v| (v as f32).to_le_bytes()).collect();
        assert!(matches!(
            raw_cube(&c64, &s, None).unwrap().data,
            NpyData::C64(_)
        ));
        assert!(matches!(
            raw_cube(&c64, &s, Some("float64")).unwrap().data,
            NpyData::F64(_)
        ));
        // complex128 is a dtype the reader knows but a radar does not send.
        for dtype in ["uint8", "complex128", "int32"] {
            let (code, m) = code_of(raw_cube(&c64, &s, Some(dtype)));
            assert_eq!(code, ErrorCode::UnsupportedDtype);
            assert!(m.contains(dtype) && m.contains("complex64"), "{m}");
        }
        let other = raw_error(NpyError::UnsupportedDtype("bool".into()));
        assert_eq!(other.code(), ErrorCode::InvalidFrame);
    }

    #[test]
    fn every_session_error_answers_one_code() {
        for (e, code) in [
            (SessionError::NotFound("s9".into()), ErrorCode::NotFound),
            (SessionError::Conflict("s1".into()), ErrorCode::Conflict),
            (SessionError::Unavailable, ErrorCode::Unavailable),
            (SessionError::Internal("x".into()), ErrorCode::Internal),
            (
                SessionError::Store(StoreError::LeaseLost("bay-1".into())),
                ErrorCode::LeaseLost,
            ),
            (
                SessionError::unprocessable(ErrorCode::InvalidScan, "no points"),
                ErrorCode::InvalidScan,
            ),
        ] {
            assert_eq!(e.code(), code, "{e}");
        }
    }

    /// A solve of four exact pairs under x 1 m, y −0.5 m, yaw 0.1 rad, one check failed.
    fn solved() -> SolutionView {
        let truth = calib::Extrinsic {
            x_m: 1.0,
            y_m: -0.5,
            yaw_rad: 0.1,
        };
        let pairs: Vec<calib::Pair> = [[3.0, 1.0], [6.0, -2.0], [9.0, 2.5], [5.0, 4.0]]
            .into_iter()
            .map(|r| calib::Pair {
                radar: r,
                lidar: truth.apply(r),
            })
            .collect();
        let solution = calib::solve(&pairs, &Default::default()).unwrap();
        let check = |name: &str, pass| Check {
            name: name.into(),
            value: Some(0.0),
            limit: 1.0,
            pass,
        };
        SolutionView {
            solution,
            positions: vec![0, 1, 2, 3],
            tags: vec![0; 4],
            walk: None,
            verdict: Verdict {
                pass: false,
                checks: vec![check("rmse_m", true), check("sigma_yaw_rad", false)],
            },
            tolerances: Default::default(),
            solution_id: 7,
            created_at_s: 1.5e9,
        }
    }

    #[test]
    fn an_export_is_in_the_session_s_frames_unless_asked_for_others() {
        let (mut s, v) = (session(), solved());
        s.config.export.child_z_m = Some(-0.8);
        let p = v.pose(&s, (None, None)).unwrap();
        assert_eq!((p.session.as_str(), p.solution_id), ("s1", 7));
        assert_eq!((p.parent.as_str(), p.child.as_str()), ("lidar", "radar"));
        assert!((p.x_m - 1.0).abs() < 1e-9 && (p.y_m + 0.5).abs() < 1e-9);
        assert!((p.yaw_rad - 0.1).abs() < 1e-9 && p.rmse_m < 1e-9);
        assert_eq!((p.z_m, p.pass), (Some(-0.8), false));
        assert_eq!(p.failed, ["sigma_yaw_rad"]);
        assert!(p.rx_calibration.is_none());
        let p = v
            .pose(&s, (Some("base_link"), Some("radar_front")))
            .unwrap();
        assert_eq!(
            (p.parent.as_str(), p.child.as_str()),
            ("base_link", "radar_front")
        );
        let (code, m) = code_of(v.pose(&s, (None, Some("lidar"))));
        assert_eq!(code, ErrorCode::MalformedRequest);
        assert!(m.contains("differ"), "{m}");
        for (frames, name) in [
            ((Some("a b"), None), "`parent`"),
            ((None, Some("")), "`child`"),
        ] {
            let (code, m) = code_of(v.pose(&s, frames));
            assert_eq!(code, ErrorCode::MalformedRequest);
            assert!(m.starts_with(name), "{m}");
        }
    }

    #[test]
    fn a_stored_solution_reads_back_with_the_store_s_id_and_time() {
        let v = solved();
        let stored = StoredSolution {
            solution: &v.solution,
            positions: &v.positions,
            tags: &v.tags,
            walk: None,
            verdict: &v.verdict,
            tolerances: &v.tolerances,
        };
        let record = SolutionRecord {
            id: 12,
            session_id: "s1".into(),
            created_at_s: 1.7e9,
            solution: serde_json::to_value(&stored).unwrap(),
        };
        let back = SolutionView::from_record(&record).unwrap();
        assert_eq!((back.solution_id, back.created_at_s), (12, 1.7e9));
        assert_eq!((back.positions, back.verdict), (v.positions, v.verdict));
        assert_eq!(back.solution.x_m, v.solution.x_m);
        let damaged = SolutionRecord {
            solution: serde_json::json!({"x_m": "one metre"}),
            ..record
        };
        let (code, m) = code_of(SolutionView::from_record(&damaged));
        assert_eq!(code, ErrorCode::Internal);
        assert!(m.contains("stored solution 12"), "{m}");
    }

    #[tokio::test]
    async fn a_sample_dropped_from_a_full_queue_and_its_retry_are_two_records() {
        let dir = std::env::temp_dir().join(format!("caltag-lost-retry-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let store = crate::store::sqlite::SqliteStore::open_with(&dir, true)
            .await
            .unwrap();
        let m = Manager::new(Arc::new(store), 1);
        let s = m
            .create(CreateSession::new("bay-1", RadarConfig::paper()))
            .await
            .unwrap();
        // A vehicle's publisher keys each scan; the first delivery found the queue full.
        let meta = UploadMeta {
            position: Some(0),
            timestamp_s: Some(12.5),
            idempotency_key: Some("scan-7".into()),
            ..Default::default()
        };
        let lost = m.record_lost(&s, Sensor::Lidar, &meta).await.unwrap();
        assert!(matches!(lost.detail, DetectionDetail::Lost(_)));
        let scan = || PointCloud::new(vec![[6.0, 0.5, -0.3]; 40], None).unwrap();
        let retry = m
            .record_lidar(&s, scan(), FrameMeta::default(), &meta)
            .await
            .unwrap();
        assert_ne!(retry.id, lost.id);
        assert!(!matches!(retry.detail, DetectionDetail::Lost(_)));
        // The retry's own retry is the same record.
        let again = m
            .record_lidar(&s, scan(), FrameMeta::default(), &meta)
            .await
            .unwrap();
        assert_eq!(again.id, retry.id);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
