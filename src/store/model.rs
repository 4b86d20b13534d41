//! The records a session keeps, owned by the store that keeps them; the HTTP and Zenoh wire
//! types live beside their APIs and convert from these.

use crate::calib::SolveOptions;
use crate::lidar::LidarConfig;
use crate::radar::RadarConfig;
use serde::{Deserialize, Serialize};

/// Everything fixed when a session is created.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct SessionConfig {
    pub radar: RadarConfig,
    #[serde(default)]
    pub lidar: LidarConfig,
    #[serde(default)]
    pub solver: SolveOptions,
    #[serde(default)]
    pub pairing: PairingConfig,
    #[serde(default)]
    pub tolerances: Tolerances,
    /// Frame names and the mounting height the exports use.
    #[serde(default)]
    pub export: ExportConfig,
    /// A tag walked through the view instead of held still at positions: uploads are paired
    /// by their timestamps (see `calib::walk`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub walk: Option<WalkConfig>,
}

impl SessionConfig {
    /// A session on `radar` held still at positions, every other setting at its default.
    pub fn new(radar: RadarConfig) -> SessionConfig {
        SessionConfig {
            radar,
            lidar: Default::default(),
            solver: Default::default(),
            pairing: Default::default(),
            tolerances: Default::default(),
            export: Default::default(),
            walk: None,
        }
    }
}

/// A walked session: every radar frame paired with the LiDAR's board track at its time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct WalkConfig {
    /// The LiDAR's scan period (s): a board's time is its scan's `timestamp` (the sweep
    /// straight ahead) plus the sweep's share of a turn to the board's azimuth,
    /// counter-clockwise.
    pub scan_period_s: f64,
    #[serde(default)]
    pub options: crate::calib::walk::WalkOptions,
}

impl WalkConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.scan_period_s.is_finite()
            && self.scan_period_s > 0.0
            && self.scan_period_s <= 1.0)
        {
            return Err("walk.scan_period_s must be above 0 and at most 1 s".into());
        }
        self.options.validate()
    }
}

/// What a solution must meet for its verdict to be `pass`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Tolerances {
    /// Largest RMSE over the inliers (m).
    pub max_rmse_m: f64,
    /// Largest protocol test RMSE (mean over the repeats, m), when the protocol ran.
    pub max_test_rmse_m: f64,
    /// Largest one-sigma uncertainty of x and y (m) and of the yaw (rad).
    pub max_sigma_xy_m: f64,
    pub max_sigma_yaw_rad: f64,
    /// Fewest inlier correspondences.
    pub min_inliers: usize,
    /// Most positions allowed to have lost a sensor's data in transit (`positions_lost`): 0
    /// unless the station has accepted a loss it cannot make good.
    pub max_positions_lost: usize,
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            max_rmse_m: 0.03,
            max_test_rmse_m: 0.05,
            max_sigma_xy_m: 0.01,
            max_sigma_yaw_rad: 0.2f64.to_radians(),
            min_inliers: 6,
            max_positions_lost: 0,
        }
    }
}

impl Tolerances {
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("max_rmse_m", self.max_rmse_m),
            ("max_test_rmse_m", self.max_test_rmse_m),
            ("max_sigma_xy_m", self.max_sigma_xy_m),
            ("max_sigma_yaw_rad", self.max_sigma_yaw_rad),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("tolerances.{name} must be a positive number"));
            }
        }
        Ok(())
    }
}

/// How uploads become correspondences (see `session::pairing`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PairingConfig {
    /// How far a detection may lie from its segment's median and still belong to it (m).
    pub still_tolerance_m: f64,
    /// How long both sensors must be still for a position to count (s).
    pub dwell_s: f64,
    /// Fewest found detections per sensor in a position.
    pub min_frames: usize,
    /// Consecutive detections away from a segment that end it (fewer are strays).
    pub break_frames: usize,
    /// Most LiDAR scans merged into one detection (this one included): each scan is detected
    /// with the session's earlier scans of its dwell. 1 detects each scan alone; at most 20.
    pub lidar_merge_scans: usize,
    /// Scans without a `position` merge when taken within this long of each other (s).
    pub lidar_merge_window_s: f64,
    /// Several tags: how far a distance between two tags may differ between the sensors for
    /// a board assignment (m): about 3σ of a difference of two distances, each off by up to
    /// the radar's ≲ 1 cm and the LiDAR board centroid's ≲ 2 cm.
    pub association_tolerance_m: f64,
    /// Several tags: how near the solved extrinsic must put a tag to a board for it to be that
    /// tag's, where the distances could not tell (m).
    pub association_gate_m: f64,
}

impl Default for PairingConfig {
    fn default() -> Self {
        PairingConfig {
            still_tolerance_m: 0.05,
            dwell_s: 1.0,
            min_frames: 3,
            break_frames: 2,
            lidar_merge_scans: 10,
            lidar_merge_window_s: 1.0,
            association_tolerance_m: 0.1,
            association_gate_m: 0.25,
        }
    }
}

impl PairingConfig {
    pub fn validate(&self) -> Result<(), String> {
        if !(self.still_tolerance_m.is_finite() && self.still_tolerance_m > 0.0) {
            return Err("pairing.still_tolerance_m must be a positive number of metres".into());
        }
        if !(self.dwell_s.is_finite() && self.dwell_s >= 0.0) {
            return Err("pairing.dwell_s must be a non-negative number of seconds".into());
        }
        if self.min_frames == 0 || self.break_frames == 0 {
            return Err("pairing.min_frames and pairing.break_frames must be at least 1".into());
        }
        if !(1..=20).contains(&self.lidar_merge_scans) {
            return Err("pairing.lidar_merge_scans must be 1 to 20".into());
        }
        if !(self.lidar_merge_window_s.is_finite()
            && (0.0..=60.0).contains(&self.lidar_merge_window_s))
        {
            return Err("pairing.lidar_merge_window_s must be 0 to 60 seconds".into());
        }
        for (name, v) in [
            ("association_tolerance_m", self.association_tolerance_m),
            ("association_gate_m", self.association_gate_m),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 5.0) {
                return Err(format!(
                    "pairing.{name} must be above 0 and at most 5 metres"
                ));
            }
        }
        Ok(())
    }
}

/// The frames an export names, and the one coordinate the calibration cannot see.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct ExportConfig {
    /// The LiDAR's frame id (tf, URDF link, Autoware parent).
    pub parent_frame: String,
    /// The radar's frame id.
    pub child_frame: String,
    /// The radar's height in the LiDAR frame (m), as mounted (typically negative: a bumper
    /// radar below a roof LiDAR). The planar calibration does not estimate it; without it the
    /// exports write 0 and say so.
    pub child_z_m: Option<f64>,
}

impl Default for ExportConfig {
    fn default() -> Self {
        ExportConfig {
            parent_frame: "lidar".into(),
            child_frame: "radar".into(),
            child_z_m: None,
        }
    }
}

impl ExportConfig {
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("export.parent_frame", &self.parent_frame),
            ("export.child_frame", &self.child_frame),
        ] {
            valid_frame(v).map_err(|e| format!("{name}: {e}"))?;
        }
        if self.parent_frame == self.child_frame {
            return Err("export.parent_frame and export.child_frame must differ".into());
        }
        if let Some(z) = self.child_z_m
            && !(z.is_finite() && z.abs() <= 100.0)
        {
            return Err(format!("export.child_z_m must be within ±100 m, not {z}"));
        }
        Ok(())
    }
}

/// A tf2 frame id as ROS 2 and URDF take it: 1–128 of `A–Z a–z 0–9 _ - . /`, not starting
/// with `/` (tf2 refuses a leading slash).
pub fn valid_frame(s: &str) -> Result<(), String> {
    let ok = (1..=128).contains(&s.len())
        && !s.starts_with('/')
        && s.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b"_-./".contains(&b));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "frame `{}` must be 1–128 of A–Z, a–z, 0–9, `_`, `-`, `.`, `/`, not starting with `/`",
            s.escape_debug()
        ))
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NewSession {
    /// A client-chosen id (Zenoh key segments name sessions); generated when absent.
    pub id: Option<String>,
    pub station: String,
    pub vehicle: Option<String>,
    pub config: SessionConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Session {
    pub id: String,
    pub station: String,
    pub vehicle: Option<String>,
    pub config: SessionConfig,
    /// Unix time (s).
    pub created_at_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Sensor {
    Radar,
    Lidar,
}

impl Sensor {
    pub fn as_str(self) -> &'static str {
        match self {
            Sensor::Radar => "radar",
            Sensor::Lidar => "lidar",
        }
    }

    pub fn parse(s: &str) -> Option<Sensor> {
        match s {
            "radar" => Some(Sensor::Radar),
            "lidar" => Some(Sensor::Lidar),
            _ => None,
        }
    }
}

/// What is kept of an uploaded frame or scan: its description, never its samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default, utoipa::ToSchema)]
pub struct FrameMeta {
    pub bytes: u64,
    pub media_type: String,
    pub dtype: Option<String>,
    pub shape: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NewDetection {
    pub session_id: String,
    pub sensor: Sensor,
    pub position: Option<i64>,
    pub timestamp_s: Option<f64>,
    /// Radar-frame (radar) or LiDAR-frame (lidar) position when found.
    pub xy_m: Option<[f64; 2]>,
    /// The detector's full output (found or not found).
    pub detail: DetectionDetail,
    pub frame: FrameMeta,
    /// A client's `Idempotency-Key`: a retry with the same key stores nothing new.
    pub idempotency_key: Option<String>,
    /// When the upload reached the service (s since the epoch); `None`: now. A queued sample's
    /// arrival, not the time its detection was stored.
    #[serde(default)]
    pub received_at_s: Option<f64>,
    /// Stored only while this lease is held: a replica that lost a station's key space (paused,
    /// cut off) cannot commit what its successor now owns.
    #[serde(skip)]
    pub fence: Option<Fence>,
    /// A radar detection's maps for the dashboard, one per tag, as JSON
    /// (`[RegionMap, …]`); stored beside the detection, not read with it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub region_maps: Option<String>,
}

/// A station lease that a write requires.
#[derive(Debug, Clone, PartialEq)]
pub struct Fence {
    pub station: String,
    pub owner: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct DetectionRecord {
    pub id: i64,
    pub session_id: String,
    pub sensor: Sensor,
    pub position: Option<i64>,
    pub timestamp_s: Option<f64>,
    pub received_at_s: f64,
    pub xy_m: Option<[f64; 2]>,
    /// The detector's output, found or not found.
    pub detail: DetectionDetail,
    pub frame: FrameMeta,
    /// The upload's idempotency key, to tell a lost sample that arrived again later.
    #[serde(skip)]
    pub idempotency_key: Option<String>,
}

impl DetectionRecord {
    /// A frame or scan that reached the service and was never detected on.
    pub fn lost(&self) -> bool {
        matches!(self.detail, DetectionDetail::Lost(_))
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Override {
    /// Kept but left out of solves.
    Excluded,
    /// Discarded: its detections no longer form a correspondence.
    Dropped,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolutionRecord {
    pub id: i64,
    pub session_id: String,
    pub created_at_s: f64,
    pub solution: serde_json::Value,
}

/// One tolerance checked against a solution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Check {
    pub name: String,
    /// Absent when the solve could not compute it (no protocol with too few pairs).
    pub value: Option<f64>,
    pub limit: f64,
    pub pass: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Verdict {
    /// Every check passed.
    pub pass: bool,
    pub checks: Vec<Check>,
}

impl Verdict {
    /// The verdict with one more check.
    pub fn with(mut self, check: Check) -> Verdict {
        self.pass &= check.pass;
        self.checks.push(check);
        self
    }
}

impl Tolerances {
    /// Judges a solution; a check whose quantity was not computed (no protocol with too few
    /// pairs) fails, since a station cannot trust what was not measured.
    pub fn judge(&self, s: &crate::calib::Solution) -> Verdict {
        let sigma = |k: usize| {
            s.covariance
                .get(k)
                .and_then(|r| r.get(k))
                .filter(|v| v.is_finite())
                .map(|v| v.max(0.0).sqrt())
        };
        let at_most = |name: &str, value: Option<f64>, limit: f64| Check {
            name: name.into(),
            value: value.filter(|v| v.is_finite()),
            limit,
            pass: value.is_some_and(|v| v <= limit),
        };
        let mut checks = vec![
            at_most("rmse_m", Some(s.rmse_m), self.max_rmse_m),
            at_most(
                "test_rmse_m",
                s.protocol.as_ref().map(|p| p.test_rmse.mean),
                self.max_test_rmse_m,
            ),
            at_most("sigma_x_m", sigma(0), self.max_sigma_xy_m),
            at_most("sigma_y_m", sigma(1), self.max_sigma_xy_m),
            at_most("sigma_yaw_rad", sigma(2), self.max_sigma_yaw_rad),
            Check {
                name: "inliers".into(),
                value: Some(s.inliers.len() as f64),
                limit: self.min_inliers as f64,
                pass: s.inliers.len() >= self.min_inliers,
            },
        ];
        // With array self-calibration, the yaw's error also holds the bias of a linear array
        // phase the chosen fit could not separate: its estimated root mean square, under the
        // same limit as σ_yaw.
        if let Some(a) = &s.array {
            let rms = match a.chosen {
                crate::calib::array::ArrayModel::Full => a.rms_yaw_error_full_rad,
                crate::calib::array::ArrayModel::Nonlinear => Some(a.rms_yaw_error_nonlinear_rad),
            };
            checks.push(at_most("array_yaw_error_rad", rms, self.max_sigma_yaw_rad));
        }
        Verdict {
            pass: checks.iter().all(|c| c.pass),
            checks,
        }
    }
}

/// The detector output kept with a detection: the radar's or the LiDAR's. Sent as the
/// outcome itself; the store reads it back by the record's sensor ([`DetectionDetail::stored`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum DetectionDetail {
    Radar(crate::radar::TagOutcome),
    Lidar(crate::lidar::LidarOutcome),
    /// A radar frame of a session with several tags: one outcome per configured tag.
    RadarTags(RadarTags),
    /// A LiDAR scan of a session with several tags: every board found (none found is a
    /// `Lidar` not-found outcome).
    LidarBoards(LidarBoards),
    Lost(Lost),
}

/// One outcome per configured tag, in the config's order (`tag` indexes it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct RadarTags {
    pub tags: Vec<crate::radar::TagOutcome>,
}

/// The boards a scan (merged with its dwell) shows, most board-like first; which tag each is
/// comes from pairing (the tags' distances, then the extrinsic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct LidarBoards {
    pub boards: Vec<crate::lidar::LidarDetection>,
}

/// One fiducial found in one upload.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sighting<'a> {
    /// The radar tag's index; `None` for a LiDAR board (unlabelled).
    pub tag: Option<usize>,
    pub xy_m: [f64; 2],
    /// Scans merged in the detection (1 for radar).
    pub scans: usize,
    pub array_response: Option<&'a crate::radar::array::ArrayResponse>,
}

/// A sample that arrived but was never detected on: kept so that a session can say which
/// positions lost data, rather than solve silently on fewer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Lost {
    Lost {
        reason: LostReason,
        /// The sample's idempotency key: the same sample detected later makes up for it.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        idempotency_key: Option<String>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum LostReason {
    /// The session's Zenoh queue was full (`zenoh.queue_depth`) and dropped its oldest sample.
    QueueFull,
}

impl Lost {
    pub fn queue_full(idempotency_key: Option<String>) -> Lost {
        Lost::Lost {
            reason: LostReason::QueueFull,
            idempotency_key,
        }
    }

    pub fn idempotency_key(&self) -> Option<&str> {
        let Lost::Lost {
            idempotency_key, ..
        } = self;
        idempotency_key.as_deref()
    }
}

impl DetectionDetail {
    /// A stored detail, read as the detector of `sensor` wrote it.
    pub fn stored(sensor: Sensor, json: &str) -> Result<DetectionDetail, serde_json::Error> {
        if let Ok(lost) = serde_json::from_str::<Lost>(json) {
            return Ok(DetectionDetail::Lost(lost));
        }
        // The store writes details compactly with serde_json, a list's one field first.
        let listed = |key: &str| json.starts_with(&format!("{{\"{key}\":"));
        Ok(match sensor {
            Sensor::Radar if listed("tags") => {
                DetectionDetail::RadarTags(serde_json::from_str(json)?)
            }
            Sensor::Lidar if listed("boards") => {
                DetectionDetail::LidarBoards(serde_json::from_str(json)?)
            }
            Sensor::Radar => DetectionDetail::Radar(serde_json::from_str(json)?),
            Sensor::Lidar => DetectionDetail::Lidar(serde_json::from_str(json)?),
        })
    }

    /// Every fiducial this upload found: a single-tag radar frame's as tag 0.
    pub fn sightings(&self) -> Vec<Sighting<'_>> {
        use crate::lidar::LidarOutcome;
        use crate::radar::TagOutcome;
        fn radar(tag: usize, o: &TagOutcome) -> Option<Sighting<'_>> {
            match o {
                TagOutcome::Found(d) => Some(Sighting {
                    tag: Some(tag),
                    xy_m: [d.x_m, d.y_m],
                    scans: 1,
                    array_response: d.array_response.as_deref(),
                }),
                TagOutcome::NotFound(_) => None,
            }
        }
        fn board(d: &crate::lidar::LidarDetection) -> Sighting<'_> {
            Sighting {
                tag: None,
                xy_m: [d.x_m, d.y_m],
                scans: d.scans.max(1),
                array_response: None,
            }
        }
        match self {
            DetectionDetail::Radar(o) => radar(0, o).into_iter().collect(),
            DetectionDetail::RadarTags(t) => t
                .tags
                .iter()
                .enumerate()
                .filter_map(|(k, o)| radar(k, o))
                .collect(),
            DetectionDetail::Lidar(LidarOutcome::Found(d)) => vec![board(d)],
            DetectionDetail::LidarBoards(b) => b.boards.iter().map(board).collect(),
            DetectionDetail::Lidar(LidarOutcome::NotFound(_)) | DetectionDetail::Lost(_) => {
                Vec::new()
            }
        }
    }

    /// Why nothing was found (`nothing_above_threshold`, `no_candidate`, …); `None` when found.
    pub fn reason(&self) -> Option<&'static str> {
        use crate::lidar::LidarOutcome;
        use crate::radar::TagOutcome;
        match self {
            DetectionDetail::Radar(TagOutcome::NotFound(n)) => Some(n.reason()),
            DetectionDetail::Lidar(LidarOutcome::NotFound(n)) => Some(n.reason()),
            DetectionDetail::Lost(_) => Some("lost"),
            DetectionDetail::RadarTags(t) if self.sightings().is_empty() => {
                t.tags.first().and_then(|o| match o {
                    TagOutcome::NotFound(n) => Some(n.reason()),
                    TagOutcome::Found(_) => None,
                })
            }
            _ => None,
        }
    }

    /// Why nothing was found, in words; `None` when found.
    pub fn explain(&self) -> Option<String> {
        use crate::lidar::LidarOutcome;
        use crate::radar::TagOutcome;
        match self {
            DetectionDetail::Radar(TagOutcome::NotFound(n)) => Some(n.to_string()),
            DetectionDetail::Lidar(LidarOutcome::NotFound(n)) => Some(n.to_string()),
            DetectionDetail::Lost(_) => {
                Some("the session's queue was full and dropped this sample before detection".into())
            }
            DetectionDetail::RadarTags(t) if self.sightings().is_empty() => Some(
                t.tags
                    .iter()
                    .enumerate()
                    .filter_map(|(k, o)| match o {
                        TagOutcome::NotFound(n) => Some(format!("tag {k}: {n}")),
                        TagOutcome::Found(_) => None,
                    })
                    .collect::<Vec<_>>()
                    .join("; "),
            ),
            _ => None,
        }
    }

    /// LiDAR scans the detection was made on (merged dwells have several); 1 for radar.
    pub fn scans(&self) -> usize {
        match self {
            DetectionDetail::Lidar(crate::lidar::LidarOutcome::Found(d)) => d.scans.max(1),
            DetectionDetail::LidarBoards(b) => {
                b.boards.iter().map(|d| d.scans.max(1)).max().unwrap_or(1)
            }
            _ => 1,
        }
    }
}
