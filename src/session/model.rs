//! The records a session keeps. These are storage-level types; the HTTP and Zenoh wire types
//! live beside their APIs and convert from these.

use crate::calib::SolveOptions;
use crate::lidar::LidarConfig;
use crate::radar::RadarConfig;
use serde::{Deserialize, Serialize};

/// Everything fixed when a session is created.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionConfig {
    pub radar: RadarConfig,
    #[serde(default)]
    pub lidar: LidarConfig,
    #[serde(default)]
    pub solver: SolveOptions,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NewSession {
    pub station: String,
    pub vehicle: Option<String>,
    pub config: SessionConfig,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Session {
    pub id: String,
    pub station: String,
    pub vehicle: Option<String>,
    pub config: SessionConfig,
    /// Unix time (s).
    pub created_at_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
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
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DetectionRecord {
    pub id: i64,
    pub session_id: String,
    pub sensor: Sensor,
    pub position: Option<i64>,
    pub timestamp_s: Option<f64>,
    pub received_at_s: f64,
    pub xy_m: Option<[f64; 2]>,
    pub detail: serde_json::Value,
    pub frame: FrameMeta,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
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
