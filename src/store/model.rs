//! The records a session keeps. These are storage-level types; the HTTP and Zenoh wire types
//! live beside their APIs and convert from these.

use crate::calib::SolveOptions;
use crate::lidar::LidarConfig;
use crate::radar::RadarConfig;
use crate::session::pairing::PairingConfig;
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
}

impl Default for Tolerances {
    fn default() -> Self {
        Tolerances {
            max_rmse_m: 0.03,
            max_test_rmse_m: 0.05,
            max_sigma_xy_m: 0.01,
            max_sigma_yaw_rad: 0.2f64.to_radians(),
            min_inliers: 6,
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
    /// The detector's full output (found or not found), as JSON.
    pub detail: serde_json::Value,
    pub frame: FrameMeta,
    /// A client's `Idempotency-Key`: a retry with the same key stores nothing new.
    pub idempotency_key: Option<String>,
    /// Stored only while this lease is held: a replica that lost a station's key space (paused,
    /// cut off) cannot commit what its successor now owns.
    #[serde(skip)]
    pub fence: Option<Fence>,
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
    #[schema(value_type = DetectionDetail)]
    pub detail: serde_json::Value,
    pub frame: FrameMeta,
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
        let checks = vec![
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
        Verdict {
            pass: checks.iter().all(|c| c.pass),
            checks,
        }
    }
}

/// The detector output kept with a detection: the radar's or the LiDAR's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(untagged)]
pub enum DetectionDetail {
    Radar(crate::radar::TagOutcome),
    Lidar(crate::lidar::LidarOutcome),
}
