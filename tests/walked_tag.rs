//! A tag carried through the view at walking pace while both sensors stream: the radar finds it
//! in every frame with its Doppler split taken out, the LiDAR in every scan at the time its
//! sweep passed the board, and the walk is paired by time, the clocks' offset estimated, into
//! the extrinsic. Issue 19's target: a 30 s walk within 1 cm / 0.2°.

use caltag::calib::walk::{self, Timed, WalkOptions};
use caltag::experiment::Geometry;
use caltag::experiment::walk::{Station, station};
use caltag::lidar::{LidarConfig, LidarOutcome};
use caltag::radar::{TagDetector, TagOutcome};
use caltag::sim::SceneKind;
use caltag::sim::radar::cube_from_frame;

/// LiDAR stamps read `LIDAR_CLOCK_LEAD_S` ahead of the radar's: a stamp on each sensor's own
/// clock, as two drivers on two hosts give them.
const LIDAR_CLOCK_LEAD_S: f64 = 0.04;
const SCAN_PERIOD_S: f64 = 0.1;

/// 30 s of the walk: a radar frame every 1/15 s (stamped at its middle), a LiDAR scan every
/// 0.1 s; each sensor's detections with their stamps.
fn record(st: &Station) -> (Vec<Timed>, Vec<Timed>, usize, usize) {
    let det = TagDetector::new(&st.sim.config).unwrap();
    let mut ws = det.workspace();
    let mut radar = Vec::new();
    let frames = 450;
    for k in 0..frames {
        let t = k as f64 / 15.0;
        let frame = st.sim.simulate(&st.scene_at(t), 1000 + k as u64);
        if let TagOutcome::Found(d) = det.detect(&cube_from_frame(&frame), &mut ws).unwrap() {
            radar.push(Timed {
                t_s: t,
                xy_m: [d.x_m, d.y_m],
            });
        }
    }
    let lidar_sim = Geometry::Station.lidar();
    let cfg = LidarConfig::default();
    let mut lidar = Vec::new();
    let scans = 300;
    for j in 0..scans {
        let stamp = j as f64 * SCAN_PERIOD_S - 0.03;
        let (scan, _) =
            lidar_sim.simulate_sweep(&|t| st.scene_at(t), stamp, SCAN_PERIOD_S, 5000 + j as u64);
        if let LidarOutcome::Found(d) = caltag::lidar::detect(&scan.cloud, &cfg) {
            let xy = [d.x_m, d.y_m];
            lidar.push(Timed {
                t_s: walk::board_time_s(stamp + LIDAR_CLOCK_LEAD_S, xy, SCAN_PERIOD_S),
                xy_m: xy,
            });
        }
    }
    (radar, lidar, frames, scans)
}

#[test]
fn a_thirty_second_walk_calibrates_within_a_centimetre_and_a_fifth_of_a_degree() {
    for (kind, seed) in [(SceneKind::Indoor, 31), (SceneKind::Cluttered, 32)] {
        let st = station(kind, seed);
        let (radar, lidar, frames, scans) = record(&st);
        println!(
            "{kind:?}: radar found the tag in {} of {frames} frames, the LiDAR the board in {} of {scans} scans",
            radar.len(),
            lidar.len()
        );
        let s = walk::solve_walk(&radar, &lidar, &WalkOptions::default()).unwrap();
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
        let blind = walk::solve_walk(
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
