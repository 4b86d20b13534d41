//! LiDAR fiducial detection against simulator ground truth, with the scenes' distractors.

use caltag::formats::pcd;
use caltag::lidar::fiducial::{LidarNotFound, LidarVerdict};
use caltag::lidar::{LidarConfig, LidarOutcome, PointCloud, detect};
use caltag::sim::lidar::{CornerMount, LidarSim};
use caltag::sim::{Scene, SceneKind, Target};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};

/// Ten scans of one dwell merged, as a station records a position.
fn dwell(sim: &LidarSim, scene: &Scene, seed: u64) -> (PointCloud, [f64; 3]) {
    let scans: Vec<_> = (0..10)
        .map(|k| sim.simulate(scene, seed * 100 + k))
        .collect();
    let truth = scans[0].target_xyz.unwrap();
    (
        PointCloud::merge(&scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>()),
        truth,
    )
}

fn visible_point(kind: SceneKind, r: f64, rng: &mut impl Rng) -> [f64; 2] {
    let empty = Scene::preset(kind, Target::None);
    loop {
        let a: f64 = rng.random_range(-50f64..50.0).to_radians();
        let p = [r * a.cos(), r * a.sin()];
        if empty.is_clear(p, 0.5) && empty.has_clear_view([0.0, 0.0], p, 0.2) {
            return p;
        }
    }
}

#[test]
fn tag_board_centroid_within_2cm_from_1_to_15m_in_every_scene() {
    let sim = LidarSim::default();
    let cfg = LidarConfig::default();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(42);
    for kind in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered] {
        let mut worst = 0.0f64;
        for (k, r) in [1.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0]
            .into_iter()
            .enumerate()
        {
            for t in 0..3 {
                let p = visible_point(kind, r, &mut rng);
                let (cloud, truth) = dwell(
                    &sim,
                    &Scene::preset(kind, Target::tag(p[0], p[1])),
                    (k * 10 + t) as u64,
                );
                match detect(&cloud, &cfg) {
                    LidarOutcome::Found(d) => {
                        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
                        assert!(e < 0.02, "{kind:?}: tag at {p:?} ({r} m) off by {e:.3} m");
                        worst = worst.max(e);
                    }
                    LidarOutcome::NotFound(n) => {
                        panic!("{kind:?}: tag at {p:?} ({r} m) not found: {n}")
                    }
                }
            }
        }
        println!("{kind:?}: worst LiDAR centroid error {:.1} mm", worst * 1e3);
    }
}

#[test]
fn a_single_scan_is_found_at_close_range() {
    let sim = LidarSim::default();
    let scan = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::tag(4.0, 1.0)),
        5,
    );
    let LidarOutcome::Found(d) = detect(&scan.cloud, &LidarConfig::default()) else {
        panic!("not found")
    };
    let t = scan.target_xyz.unwrap();
    assert!((d.x_m - t[0]).hypot(d.y_m - t[1]) < 0.03);
    assert_eq!(d.verdict, LidarVerdict::Good);
}

#[test]
fn corner_reflector_apex_behind_its_foam_board() {
    let sim = LidarSim::default();
    let cfg = LidarConfig::corner_reflector(sim.trihedral_edge_m);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    for (k, r) in [2.0, 5.0, 8.0, 12.0, 15.0].into_iter().enumerate() {
        let p = visible_point(SceneKind::Indoor, r, &mut rng);
        let (cloud, truth) = dwell(
            &sim,
            &Scene::preset(SceneKind::Indoor, Target::corner(p[0], p[1])),
            500 + k as u64,
        );
        let d = match detect(&cloud, &cfg) {
            LidarOutcome::Found(d) => d,
            LidarOutcome::NotFound(n) => panic!("corner reflector at {p:?} not found: {n}"),
        };
        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
        assert!(e < 0.02, "apex at {p:?} off by {e}");
    }
}

#[test]
fn bare_corner_reflector_apex_from_its_inner_faces() {
    let sim = LidarSim {
        corner_mount: CornerMount::Bare,
        ..LidarSim::default()
    };
    let cfg = LidarConfig::bare_corner_reflector(sim.trihedral_edge_m);
    let mut rng = rand_pcg::Pcg64::seed_from_u64(17);
    for (k, r) in [1.5, 3.0, 5.0].into_iter().enumerate() {
        let p = visible_point(SceneKind::Indoor, r, &mut rng);
        let (cloud, truth) = dwell(
            &sim,
            &Scene::preset(SceneKind::Indoor, Target::corner(p[0], p[1])),
            700 + k as u64,
        );
        let d = match detect(&cloud, &cfg) {
            LidarOutcome::Found(d) => d,
            LidarOutcome::NotFound(n) => panic!("bare corner reflector at {p:?} not found: {n}"),
        };
        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
        assert!(e < 0.02, "apex at {p:?} off by {e}");
    }
}

#[test]
fn no_fiducial_means_not_found_not_a_distractor() {
    let sim = LidarSim::default();
    for kind in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered] {
        let (cloud, _) = {
            let scans: Vec<_> = (0..10)
                .map(|k| sim.simulate(&Scene::preset(kind, Target::None), k))
                .collect();
            (
                PointCloud::merge(&scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>()),
                (),
            )
        };
        match detect(&cloud, &LidarConfig::default()) {
            LidarOutcome::NotFound(LidarNotFound::NoCandidate { .. }) => {}
            other => panic!("{kind:?}: {other:?}"),
        }
    }
}

#[test]
fn pcd_and_npy_scans_detect_alike() {
    let sim = LidarSim::default();
    let scan = sim.simulate(&Scene::preset(SceneKind::Open, Target::tag(3.0, -1.0)), 9);
    let want = detect(&scan.cloud, &LidarConfig::default());
    let i = scan.cloud.intensity.clone().unwrap();
    for enc in [
        pcd::Encoding::Ascii,
        pcd::Encoding::Binary,
        pcd::Encoding::BinaryCompressed,
    ] {
        let c = PointCloud::from_bytes(&pcd::write(&scan.cloud.points, Some(&i), enc)).unwrap();
        let got = detect(&c, &LidarConfig::default());
        match (&want, &got) {
            (LidarOutcome::Found(a), LidarOutcome::Found(b)) => {
                assert!((a.x_m - b.x_m).abs() < 1e-4 && (a.y_m - b.y_m).abs() < 1e-4)
            }
            _ => panic!("{enc:?}: {got:?}"),
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn pcd_reader_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..600), header in 0usize..4, cut in 0usize..64) {
        let heads = [
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary\n",
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA binary_compressed\n",
            "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 1\nPOINTS 2\nDATA ascii\n",
            "VERSION 0.7\nFIELDS _ x y z\nSIZE 1 8 8 8\nTYPE U F F F\nCOUNT 7 1 1 1\nWIDTH 4000000000\nHEIGHT 1\nDATA binary\n",
        ];
        let mut b = heads[header].as_bytes().to_vec();
        b.truncate(b.len().saturating_sub(cut));
        b.extend_from_slice(&bytes);
        let _ = pcd::read(&b);
        let _ = PointCloud::from_bytes(&bytes);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(60))]

    #[test]
    fn detection_and_solver_never_panic_on_arbitrary_input(
        pts in proptest::collection::vec((-1e6f64..1e6, -1e6f64..1e6, -1e3f64..1e3), 1..400),
        pairs in proptest::collection::vec((-1e4f64..1e4, -1e4f64..1e4, -1e4f64..1e4, -1e4f64..1e4), 0..12),
        scale in prop_oneof![Just(1e-3), Just(1.0), Just(1e6)],
    ) {
        let cloud = PointCloud::new(pts.iter().map(|p| [p.0 * scale, p.1 * scale, p.2]).collect(), None).unwrap();
        if let LidarOutcome::Found(d) = detect(&cloud, &LidarConfig::default()) {
            prop_assert!(d.x_m.is_finite() && d.y_m.is_finite() && d.z_m.is_finite(), "{d:?}");
        }
        let pairs: Vec<caltag::calib::Pair> = pairs.iter().map(|p| caltag::calib::Pair { radar: [p.0, p.1], lidar: [p.2, p.3] }).collect();
        // Either a typed error or a solution that is a rigid motion fitting the pairs as it says.
        if let Ok(sol) = caltag::calib::solve(&pairs, &caltag::calib::SolveOptions::default()) {
            prop_assert!(pairs.len() >= 2, "solved {} pairs", pairs.len());
            prop_assert!(sol.x_m.is_finite() && sol.y_m.is_finite() && sol.yaw_rad.is_finite(), "{sol:?}");
            prop_assert_eq!(sol.residuals_m.len(), pairs.len());
            let (c, s) = (sol.yaw_rad.cos(), sol.yaw_rad.sin());
            for (k, p) in pairs.iter().enumerate().filter(|_| sol.range_bias_m.is_none()) {
                let q = [c * p.radar[0] - s * p.radar[1] + sol.x_m, s * p.radar[0] + c * p.radar[1] + sol.y_m];
                let r = (q[0] - p.lidar[0]).hypot(q[1] - p.lidar[1]);
                prop_assert!((r - sol.residuals_m[k]).abs() <= 1e-6 * (1.0 + r), "pair {}: {} vs {}", k, r, sol.residuals_m[k]);
            }
        }
    }
}

/// Height priors narrow the search; one the scan contradicts is a typed not-found naming the
/// heights the candidates had, never another pick.
#[test]
fn a_height_prior_that_contradicts_the_scan_is_a_typed_not_found() {
    let sim = LidarSim {
        height_m: 1.2,
        ..LidarSim::default()
    };
    let scene = Scene::station(
        SceneKind::Indoor,
        Target::tag(5.0, -0.5),
        0.55,
        &[[0.0, 0.0], [0.1, -0.3]],
        3,
    )
    .facing([0.1, -0.3]);
    let scans: Vec<_> = (0..10)
        .map(|f| sim.simulate(&scene, 900 + f).cloud)
        .collect();
    let cloud = PointCloud::merge(&scans);
    let right = LidarConfig {
        fiducial_height_above_floor_m: Some(0.55),
        ..LidarConfig::default()
    };
    let LidarOutcome::Found(d) = detect(&cloud, &right) else {
        panic!("not found with the right prior")
    };
    assert!((d.x_m - 5.0).hypot(d.y_m + 0.5) < 0.02);
    assert!((d.height_above_floor_m - 0.55).abs() < 0.1);
    let wrong = LidarConfig {
        fiducial_height_above_floor_m: Some(1.6),
        ..LidarConfig::default()
    };
    match detect(&cloud, &wrong) {
        LidarOutcome::NotFound(LidarNotFound::PriorExcludes {
            candidates,
            heights_above_floor_m,
        }) => {
            assert!(candidates >= 1);
            assert!(
                heights_above_floor_m.iter().any(|h| (h - 0.55).abs() < 0.1),
                "{heights_above_floor_m:?}"
            );
        }
        other => panic!("{other:?}"),
    }
    let lidar_frame = LidarConfig {
        fiducial_height_m: Some(0.55 - 1.2),
        ..LidarConfig::default()
    };
    assert!(matches!(
        detect(&cloud, &lidar_frame),
        LidarOutcome::Found(_)
    ));
}

#[path = "scenes/backpack.rs"]
mod backpack;
use backpack::{BACKPACK, HIDDEN, IN_REACH, backpack_station};

#[test]
fn the_scenery_of_other_positions_rules_out_a_look_alike_that_stood_still() {
    use caltag::lidar::{Scenery, detect_with_scenery};
    let sim = LidarSim::roof(caltag::sim::lidar::Head::vlp16(), 1.8);
    let cfg = LidarConfig::default();
    let dwell_of = |board: [f64; 2], seed: u64| {
        let scans: Vec<_> = (0..10)
            .map(|k| sim.simulate(&backpack_station(board), seed * 100 + k))
            .collect();
        let truth = scans[0].target_xyz.unwrap();
        (scans, truth)
    };
    let merged = |scans: &[caltag::sim::lidar::LidarScan]| {
        PointCloud::merge(&scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>())
    };
    let backpack = BACKPACK;
    let near_backpack = |o: &LidarOutcome| match o {
        LidarOutcome::Found(d) => (d.x_m - backpack[0]).hypot(d.y_m - backpack[1]) < 0.4,
        LidarOutcome::NotFound(_) => false,
    };
    let (hidden, _) = dwell_of(HIDDEN, 1);
    assert_eq!(hidden[0].target_beams, 0, "no ring crosses the low board");
    let alone = detect(&merged(&hidden), &cfg);
    assert!(
        near_backpack(&alone),
        "without the scenery the backpack passes for the board: {alone:?}"
    );
    let mut scenery = Scenery::new();
    for (k, at) in IN_REACH.into_iter().enumerate() {
        let (scans, truth) = dwell_of(at, 2 + k as u64);
        let LidarOutcome::Found(d) = detect_with_scenery(&merged(&scans), &cfg, Some(&scenery))
        else {
            panic!("the board at {at:?} is in reach");
        };
        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
        assert!(e < 0.02, "{at:?}: {e} m off, {d:?}");
        assert!(scenery.add_dwell(
            scans.iter().map(|s| s.cloud.points.iter().copied()),
            [d.x_m, d.y_m]
        ));
    }
    match detect_with_scenery(&merged(&hidden), &cfg, Some(&scenery)) {
        LidarOutcome::NotFound(LidarNotFound::NoCandidate { scenery, .. }) => {
            assert!(scenery >= 1, "the backpack's crossing is the scenery's")
        }
        other => panic!("the board is out of reach and the backpack stood still: {other:?}"),
    }
}

/// A person holds the board's pole at arm's length, the hand on its top 1.1 m up, the board at
/// a bumper radar's height below it. A ring crossing the sloping arm near the hand shows a
/// solid patch of about the board's width, with the pole under one end of it. Swept over the
/// holder's bearing and the board's place, for a LiDAR at the board's height (the board falls
/// between its two middle rings 10–12 m out) and a roof LiDAR (the bonnet hides the board near
/// the car):
/// every dwell gives the board's centre within 2 cm or a not-found, never the arm.
#[test]
fn a_held_poles_arm_is_never_taken_for_the_board() {
    use caltag::sim::lidar::{Head, Surface};
    use caltag::sim::scenes::Mount;
    let cfg = LidarConfig::default();
    let low = LidarSim {
        head: Head::os1(32),
        height_m: 0.5,
        ..LidarSim::default()
    };
    let setups = [
        (low.clone(), [0.1, -0.3], 0.49, [10.2, 10.9, 11.6]),
        (low, [0.1, -0.3], 0.45, [10.2, 10.9, 11.6]),
        (
            LidarSim::roof(Head::os1(32), 2.2),
            [2.0, -0.3],
            0.45,
            [2.4, 2.8, 3.2],
        ),
    ];
    let (mut arm_crossed, mut found, mut crossed, mut seed) = (0, 0, 0, 0u64);
    for (sim, radar, height, ranges) in &setups {
        for r in ranges {
            for az in [-35f64, -10.0, 20.0] {
                for bearing in [-45f64, -25.0, -5.0, 15.0, 35.0] {
                    let p = [r * az.to_radians().cos(), r * az.to_radians().sin()];
                    let scene = Scene::preset(SceneKind::Open, Target::tag(p[0], p[1]))
                        .with_target_height(*height)
                        .with_mount(Mount::HandHeld {
                            bearing_rad: bearing.to_radians(),
                        })
                        .facing(*radar);
                    seed += 1;
                    let scans: Vec<_> = (0..10)
                        .map(|k| sim.simulate(&scene, seed * 100 + k))
                        .collect();
                    let truth = scans[0].target_xyz.unwrap();
                    crossed += usize::from(scans[0].target_beams > 0);
                    // Returns from the arm: the holder's, above the hand and off the pole.
                    let hand_z = 1.1 - sim.height_m;
                    if scans.iter().any(|s| {
                        s.cloud.points.iter().zip(&s.surfaces).any(|(q, su)| {
                            *su == Surface::Mount
                                && q[2] > hand_z
                                && q[2] < hand_z + 0.2
                                && (q[0] - truth[0]).hypot(q[1] - truth[1]) > 0.06
                        })
                    }) {
                        arm_crossed += 1;
                    }
                    let cloud = PointCloud::merge(
                        &scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>(),
                    );
                    if let LidarOutcome::Found(d) = detect(&cloud, &cfg) {
                        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
                        assert!(
                            e < 0.02,
                            "board at {p:?}, LiDAR {} m up, holder at {bearing}°: found {e:.3} m off at z {:.2} ({} rings)",
                            sim.height_m,
                            d.z_m,
                            d.rings
                        );
                        found += 1;
                    }
                }
            }
        }
    }
    eprintln!(
        "{arm_crossed} of {seed} dwells crossed the arm; the board crossed in {crossed}, found in {found}"
    );
    assert!(
        arm_crossed >= 100,
        "only {arm_crossed} dwells crossed the arm"
    );
    assert_eq!(found, crossed, "a board a ring crossed was missed");
}

/// A board on a mast, leaning back 8° and turned 30° from a VLP-16 1.2 m up, 6 m away in a
/// cluttered hall: one ring crosses it near its bottom edge, 85 returns over the dwell. Their
/// range noise happens to bend the fitted profile 8.5 ± 1.9 m⁻¹ (a 4.4σ draw from flat, one
/// board in some 10 000): with the curvature judged at 3σ the board was taken for a curved
/// body. Every return of that ring is the board's (the simulator labels them).
#[test]
fn a_flat_board_whose_noise_bends_its_one_ring_is_still_the_board() {
    use caltag::sim::lidar::Head;
    use caltag::sim::scenes::{Floor, Mount};
    let radar = [0.1, -0.3];
    let p = [5.757159801385255, -1.815328237882424];
    let (tilt, turn) = (0.1441499937730962, -0.5205711252243216);
    let scene = Scene::station(
        SceneKind::Cluttered,
        Target::tag(p[0], p[1]),
        0.7675866642589344,
        &[[0.0, 0.0], radar],
        2211,
    )
    .with_mount(Mount::MastOnBase)
    .with_board_pose(tilt, turn)
    .with_floor(Floor {
        tilt_rad: 0.04027646606965416,
        direction_rad: 5.378744444728212,
    })
    .facing(radar);
    let sim = LidarSim {
        head: Head::vlp16(),
        height_m: 1.2,
        ..LidarSim::default()
    };
    let (cloud, truth) = dwell(&sim, &scene, 2211);
    match detect(&cloud, &LidarConfig::default()) {
        LidarOutcome::Found(d) => {
            let [k, sk] = d.curvature_per_m.unwrap();
            assert!(k - 3.0 * sk > 2.0, "the noise bends it: {k} ± {sk}");
            // 2 cm, and what one ring 8.5 cm below the centre sees of a board leaning 8°.
            let bound = 0.02 + (truth[2] - d.z_m).abs() * tilt.tan();
            let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
            assert!(e < bound, "{e:.4} m off (bound {bound:.4}): {d:?}");
        }
        LidarOutcome::NotFound(n) => panic!("the board is in reach: {n}"),
    }
}
