//! Several tags at once: three tags with their own modulation frequencies carried to three
//! placements of a station (roof LiDAR, bumper radar, tripods, distractors) give nine
//! correspondences; the LiDAR's boards are told apart by the tags' pairwise distances alone.

use caltag::calib::associate::{self, AssociationError};
use caltag::calib::{Pair, kabsch};
use caltag::experiment::Geometry;
use caltag::experiment::several::Station;
use caltag::lidar::{LidarConfig, PointCloud, detect_boards};
use caltag::radar::{TagDetector, TagOutcome};
use caltag::sim::SceneKind;
use caltag::sim::radar::cube_from_frame;

fn station(kind: SceneKind, seed: u64) -> Station {
    Station::new(kind, seed)
}

/// One placement: the radar's three detections, the LiDAR's boards over a 5-scan dwell, and
/// the truth of which board is which tag.
struct Capture {
    radar: Vec<[f64; 2]>,
    boards: Vec<[f64; 2]>,
    /// For each tag, the board nearest its true centre.
    truth: Vec<usize>,
}

fn capture(st: &Station, p: usize, seed: u64) -> Capture {
    let scene = st.scene(p, seed);
    let det = TagDetector::new(&st.sim.config).unwrap();
    let frame = st.sim.simulate(&scene, seed);
    let radar: Vec<[f64; 2]> = det
        .detect_all(&cube_from_frame(&frame), &mut det.workspace())
        .unwrap()
        .into_iter()
        .enumerate()
        .map(|(t, o)| match o {
            TagOutcome::Found(d) => [d.x_m, d.y_m],
            TagOutcome::NotFound(n) => panic!("placement {p}, tag {t}: {n}"),
        })
        .collect();
    let lidar = Geometry::Station.lidar();
    let scans: Vec<_> = (0..5)
        .map(|k| lidar.simulate(&scene, seed * 10 + k))
        .collect();
    let mut centres = vec![scans[0].target_xyz.unwrap()];
    centres.extend(scans[0].more_tags_xyz.iter().copied());
    let clouds: Vec<PointCloud> = scans.into_iter().map(|s| s.cloud).collect();
    let boards: Vec<[f64; 2]> =
        detect_boards(&PointCloud::merge(&clouds), &LidarConfig::default(), None)
            .unwrap()
            .iter()
            .map(|d| [d.x_m, d.y_m])
            .collect();
    let truth = centres
        .iter()
        .map(|c| {
            let (b, d) = boards
                .iter()
                .enumerate()
                .map(|(b, q)| (b, (q[0] - c[0]).hypot(q[1] - c[1])))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            assert!(
                d < 0.1,
                "placement {p}: no board within 0.1 m of {c:?} ({boards:?})"
            );
            b
        })
        .collect();
    Capture {
        radar,
        boards,
        truth,
    }
}

/// A distance seen by both sensors differs by their position errors: the radar's ≲ 1 cm and
/// the LiDAR board centroid's ≲ 2 cm here, so 3σ of a difference stays below 0.1 m, while the
/// layout's distances differ by metres.
const TOLERANCE_M: f64 = 0.1;

#[test]
fn three_tags_at_three_placements_calibrate_a_station() {
    for (kind, seed) in [(SceneKind::Indoor, 11), (SceneKind::Cluttered, 12)] {
        let st = station(kind, seed);
        let mut pairs = Vec::new();
        for p in 0..3 {
            let c = capture(&st, p, seed * 100 + p as u64);
            let a = associate::by_distances(&c.radar, &c.boards, TOLERANCE_M)
                .unwrap_or_else(|e| panic!("{kind:?} placement {p}: {e}"));
            for m in &a.matches {
                assert_eq!(
                    m.board, c.truth[m.tag],
                    "{kind:?} placement {p}, tag {}",
                    m.tag
                );
                pairs.push(Pair {
                    radar: c.radar[m.tag],
                    lidar: c.boards[m.board],
                });
            }
        }
        assert_eq!(pairs.len(), 9);
        let e = kabsch(&pairs).unwrap();
        let dt = (e.x_m - st.truth.x_m).hypot(e.y_m - st.truth.y_m);
        let dyaw = (e.yaw_rad - st.truth.yaw_rad).abs().to_degrees();
        println!(
            "{kind:?}: 3 tags × 3 placements: translation {:.2} mm, yaw {dyaw:.4}°",
            dt * 1e3
        );
        // Nine pairs of ≈ 3 mm rms each (radar and LiDAR centroid) put the translation's σ near
        // 1 mm and the yaw's near 3 mm / (√9 × 5 m of spread) = 0.011°: bounds at 3σ and 4σ
        // (measured 0.9 and 0.7 mm, 0.004° and 0.021°), well inside the 1 cm / 0.2° target.
        assert!(dt < 0.003 && dyaw < 0.05, "{kind:?}: {dt} m, {dyaw}°");
        // Once solved, the extrinsic alone tells the boards apart too.
        for p in 0..3 {
            let c = capture(&st, p, seed * 100 + p as u64);
            let a = associate::by_extrinsic(&c.radar, &c.boards, &e, 0.15).unwrap();
            for m in &a.matches {
                assert_eq!(m.board, c.truth[m.tag]);
            }
        }
    }
}

/// Two tags are a mirror pair: their one distance matches either order, so the placement is
/// reported ambiguous rather than guessed.
#[test]
fn two_tags_alone_are_reported_ambiguous() {
    let st = station(SceneKind::Indoor, 21);
    let c = capture(&st, 0, 2100);
    let boards: Vec<[f64; 2]> = c.truth[..2].iter().map(|&b| c.boards[b]).collect();
    let e = associate::by_distances(&c.radar[..2], &boards, TOLERANCE_M).unwrap_err();
    assert!(
        matches!(e, AssociationError::Ambiguous { count: 2, .. }),
        "{e}"
    );
}
