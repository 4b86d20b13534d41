//! A tag carried through the view at walking pace while both sensors stream: the radar finds it
//! in every frame with its Doppler split taken out, the LiDAR in every scan at the time its
//! sweep passed the board, and the walk is paired by time, the clocks' offset estimated, into
//! the extrinsic. Issue 19's target: a 30 s walk within 1 cm / 0.2°.

use caltag::calib::walk::{self as calib_walk, WalkOptions};
use caltag::experiment::walk::{self, record, station};
use caltag::sim::SceneKind;

/// LiDAR stamps read this far ahead of the radar's: a stamp on each sensor's own clock, as two
/// drivers on two hosts give them.
const LIDAR_CLOCK_LEAD_S: f64 = 0.04;

#[test]
fn a_thirty_second_walk_calibrates_within_a_centimetre_and_a_fifth_of_a_degree() {
    for (kind, seed) in [(SceneKind::Indoor, 31), (SceneKind::Cluttered, 32)] {
        let st = station(kind, seed);
        let walk::Recorded {
            radar,
            lidar,
            frames,
            scans,
        } = record(&st, LIDAR_CLOCK_LEAD_S, 0);
        println!(
            "{kind:?}: radar found the tag in {} of {frames} frames, the LiDAR the board in {} of {scans} scans",
            radar.len(),
            lidar.len()
        );
        let s = calib_walk::solve_walk(&radar, &lidar, &WalkOptions::default()).unwrap();
        let dt = (s.extrinsic.x_m - st.truth.x_m).hypot(s.extrinsic.y_m - st.truth.y_m);
        let dyaw = (s.extrinsic.yaw_rad - st.truth.yaw_rad).abs().to_degrees();
        println!(
            "{kind:?}: 30 s walk, {} pairs, offset {:.4} s (truth {LIDAR_CLOCK_LEAD_S}), rmse {:.2} mm: {:.2} mm, {dyaw:.4}°",
            s.pairs,
            s.clock_offset_s,
            s.rmse_m * 1e3,
            dt * 1e3
        );
        // The target is 1 cm / 0.2°. About 400 pairs of ≈ 15 mm residual (a single scan's board
        // centroid) leave the fit's random error under 1 mm; what is left is the single scans'
        // bias (the board's face seen from one side as it passes) and the offset's error times
        // the walking speed: bounds 8 mm and 0.08°, a station's (measured 3.8–4.5 mm,
        // 0.031–0.038°).
        assert!(dt < 0.008 && dyaw < 0.08, "{kind:?}: {dt} m, {dyaw}°");
        // The offset to within 5 ms (5 mm of the walk at 1 m/s; measured 0.8–1.5 ms off).
        assert!(
            (s.clock_offset_s - LIDAR_CLOCK_LEAD_S).abs() < 0.005,
            "offset {}",
            s.clock_offset_s
        );
        // Paired at the offset unknown (0), the same walk is worse by the 4 cm it slides.
        let blind = calib_walk::solve_walk(
            &radar,
            &lidar,
            &WalkOptions {
                clock_offset_s: Some(0.0),
                ..WalkOptions::default()
            },
        )
        .unwrap();
        assert!(
            blind.rmse_m > s.rmse_m * 1.2,
            "{} vs {}",
            blind.rmse_m,
            s.rmse_m
        );
    }
}
