//! A tag carried through the view at walking pace: a zigzag at the vehicle station (roof
//! LiDAR, bumper radar), the tag on a pole held by a person walking, for the walk's tests and
//! experiments.

use crate::calib::Extrinsic;
use crate::experiment::{Geometry, STATION_RADAR_HEIGHT_M};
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
