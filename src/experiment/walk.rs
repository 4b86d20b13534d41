//! A tag carried through the view at walking pace: a zigzag at the vehicle station (roof
//! LiDAR, bumper radar), the tag on a pole held by a person walking, for the walk's tests and
//! experiments.

use crate::calib::Extrinsic;
use crate::calib::walk::{Timed, board_time_s};
use crate::experiment::{Geometry, STATION_RADAR_HEIGHT_M};
use crate::lidar::{LidarConfig, LidarOutcome};
use crate::radar::{TagDetector, TagOutcome};
use crate::sim::radar::cube_from_frame;
use crate::sim::scenes::Mount;
use crate::sim::{RadarSim, Scene, SceneKind, Target};

/// The walk in the radar frame: a zigzag over 3.5–8 m and ±30° at 1 m/s, 29.3 m long.
pub const CORNERS: [[f64; 2]; 8] = [
    [4.0, -1.5],
    [7.5, 1.0],
    [4.5, 2.0],
    [8.0, -2.5],
    [5.0, 0.5],
    [7.5, 3.0],
    [4.0, -1.0],
    [7.0, -1.5],
];
pub const SPEED_MPS: f64 = 1.0;

/// Where the walk is at `t` (s from its start) and its velocity, in the radar frame; standing
/// at the last corner after it ends.
pub fn walk_at(t: f64) -> ([f64; 2], [f64; 2]) {
    let mut left = (t * SPEED_MPS).max(0.0);
    for w in CORNERS.windows(2) {
        let (dx, dy) = (w[1][0] - w[0][0], w[1][1] - w[0][1]);
        let len = dx.hypot(dy);
        if left <= len {
            let u = left / len;
            let v = [SPEED_MPS * dx / len, SPEED_MPS * dy / len];
            return ([w[0][0] + u * dx, w[0][1] + u * dy], v);
        }
        left -= len;
    }
    (CORNERS[CORNERS.len() - 1], [0.0, 0.0])
}

pub struct Station {
    /// The radar at the station's pose, its config allowing walking speeds.
    pub sim: RadarSim,
    /// The true extrinsic.
    pub truth: Extrinsic,
    /// The hall with the person and the tag, everything but where they are.
    pub base: Scene,
}

/// The station laid out clear of the whole walk.
pub fn station(kind: SceneKind, seed: u64) -> Station {
    let mut sim = RadarSim::paper();
    sim.pose = Geometry::Station.radar_pose(0.04);
    sim.config.processing.max_radial_speed_mps = 1.5;
    let radar_xy = [sim.pose.x, sim.pose.y];
    let along: Vec<[f64; 2]> = (0..60)
        .map(|k| sim.pose.to_scene(walk_at(k as f64 * 0.5).0))
        .collect();
    let base = Scene::station_for(
        kind,
        &along,
        STATION_RADAR_HEIGHT_M,
        &[[0.0, 0.0], radar_xy],
        seed,
    )
    .facing(radar_xy)
    .with_mount(Mount::HandHeld { bearing_rad: 0.5 });
    Station {
        truth: Extrinsic {
            x_m: sim.pose.x,
            y_m: sim.pose.y,
            yaw_rad: sim.pose.yaw,
        },
        sim,
        base,
    }
}

impl Station {
    /// The scene at time `t`: the tag (and the person carrying it) on the walk, moving.
    pub fn scene_at(&self, t: f64) -> Scene {
        let (p, v) = walk_at(t);
        let q = self.sim.pose.to_scene(p);
        let (s, c) = self.sim.pose.yaw.sin_cos();
        let mut scene = self.base.clone();
        scene.target = Target::tag(q[0], q[1]);
        scene.target_velocity_mps = [c * v[0] - s * v[1], s * v[0] + c * v[1]];
        scene
    }
}

/// The LiDAR's scan period (s): 10 Hz.
pub const SCAN_PERIOD_S: f64 = 0.1;

/// A walk's detections, each sensor's with its stamps.
pub struct Recorded {
    pub radar: Vec<Timed>,
    pub lidar: Vec<Timed>,
    /// Radar frames and LiDAR scans taken.
    pub frames: usize,
    pub scans: usize,
}

/// 30 s of the walk: a radar frame every 1/15 s (stamped at its middle), a LiDAR scan every
/// 0.1 s stamped on a clock `lidar_clock_lead_s` ahead, each scan detected alone with default
/// settings at the time its sweep passed the board; `seed` picks the noise.
pub fn record(st: &Station, lidar_clock_lead_s: f64, seed: u64) -> Recorded {
    let base = seed.wrapping_mul(100_003);
    let det = TagDetector::new(&st.sim.config).expect("the station's radar config is valid");
    let mut ws = det.workspace();
    let frames = 450;
    let radar = (0..frames)
        .filter_map(|k| {
            let t = k as f64 / 15.0;
            let frame = st.sim.simulate(&st.scene_at(t), base + 1000 + k as u64);
            match det.detect(&cube_from_frame(&frame), &mut ws) {
                Ok(TagOutcome::Found(d)) => Some(Timed {
                    t_s: t,
                    xy_m: [d.x_m, d.y_m],
                }),
                _ => None,
            }
        })
        .collect();
    let lidar_sim = Geometry::Station.lidar();
    let cfg = LidarConfig::default();
    let scans = 300;
    let lidar = (0..scans)
        .filter_map(|j| {
            let stamp = j as f64 * SCAN_PERIOD_S - 0.03;
            let (scan, _) = lidar_sim.simulate_sweep(
                &|t| st.scene_at(t),
                stamp,
                SCAN_PERIOD_S,
                5000 + j as u64,
            );
            match crate::lidar::detect(&scan.cloud, &cfg) {
                LidarOutcome::Found(d) => {
                    let xy = [d.x_m, d.y_m];
                    Some(Timed {
                        t_s: board_time_s(stamp + lidar_clock_lead_s, xy, SCAN_PERIOD_S),
                        xy_m: xy,
                    })
                }
                LidarOutcome::NotFound(_) => None,
            }
        })
        .collect();
    Recorded {
        radar,
        lidar,
        frames,
        scans,
    }
}
