//! A station scene shared by the LiDAR and CLI tests.

use caltag::sim::scenes::{Distractor, Mount};
use caltag::sim::{Scene, SceneKind, Target};

pub const BACKPACK: [f64; 2] = [8.461, 4.747];

/// Where the board stands below a roof VLP-16's beams, 2 m from the car.
pub const HIDDEN: [f64; 2] = [1.98, 2.03];

/// Positions where one or two rings cross the board.
pub const IN_REACH: [[f64; 2]; 2] = [[6.5, -1.5], [6.0, 2.0]];

/// A roof VLP-16 at 1.8 m, a backpack seen side-on on a chair 9.6 m out (one ring crosses it,
/// 18 cm wide and flat: every check of the board's shape passes), and the tag on a light stand
/// at three positions of a station. At the third the board stands 2 m from the car, below the
/// beams: no ring crosses it.
pub fn backpack_station(board: [f64; 2]) -> Scene {
    let mut s = Scene::preset(SceneKind::Open, Target::tag(board[0], board[1]))
        .with_target_height(0.42)
        .with_mount(Mount::LightStand { leg_phase_rad: 0.3 })
        .facing([2.0, -0.3]);
    s.distractors.push(Distractor::BackpackOnChair {
        position: BACKPACK,
        yaw_rad: 2.119,
    });
    s
}
