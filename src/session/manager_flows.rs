//! The manager end to end on simulated stations, on a SQLite store: frames and scans through
//! `record_radar` and `record_lidar`, pairing, solving, overrides and losses; a dwell whose
//! board is carried away; several tags at once; a walked session; and what `create` refuses.
//! The station is the end-of-line one ([`Geometry::Station`]): a roof LiDAR 1.9 m up, the
//! bumper radar 2 m ahead of it and 0.3 m right, the tag on a tripod at the radar's height.

use super::*;
use crate::experiment::Geometry;
use crate::sim::lidar::LidarSim;
use crate::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use crate::store::sqlite::SqliteStore;

/// A manager on a fresh SQLite store in a temp dir, removed when dropped.
struct Bench {
    m: Manager,
    dir: std::path::PathBuf,
}

impl Drop for Bench {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

async fn bench(name: &str) -> Bench {
    let dir = std::env::temp_dir().join(format!("caltag-flow-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let store = SqliteStore::open_with(&dir, true).await.unwrap();
    Bench {
        m: Manager::new(Arc::new(store), 2),
        dir,
    }
}

fn at(position: Option<i64>, t_s: f64) -> UploadMeta {
    UploadMeta {
        position,
        timestamp_s: Some(t_s),
        ..Default::default()
    }
}

/// The station's radar (yawed 0.04 rad), its roof LiDAR and the radar's pose.
fn station() -> (RadarSim, LidarSim, Pose2) {
    let pose = Geometry::Station.radar_pose(0.04);
    let mut rsim = RadarSim::paper();
    rsim.pose = pose;
    (rsim, Geometry::Station.lidar(), pose)
}

/// The hall laid out once for every place of a test (range m, azimuth degrees from the radar),
/// its distractors clear of each and of the sight lines to it, so that only the tag moves.
struct Hall {
    empty: Scene,
    places: Vec<[f64; 2]>,
}

impl Hall {
    fn new(pose: &Pose2, places: &[(f64, f64)]) -> Hall {
        let places: Vec<[f64; 2]> = places
            .iter()
            .map(|&(r, a)| {
                let a = f64::to_radians(a);
                pose.to_scene([r * a.cos(), r * a.sin()])
            })
            .collect();
        let facing = [pose.x, pose.y];
        let empty = Scene::station_for(
            SceneKind::Open,
            &places,
            crate::experiment::STATION_RADAR_HEIGHT_M,
            &[[0.0, 0.0], facing],
            7,
        )
        .facing(facing);
        Hall { empty, places }
    }

    /// The hall with the tag at place `k`.
    fn tag_at(&self, k: usize) -> Scene {
        let mut s = self.empty.clone();
        s.target = Target::tag(self.places[k][0], self.places[k][1]);
        s
    }
}

/// A scan of `scene` from `lsim` (seeded) recorded with `meta`: the record, and the scan's
/// truth (its cloud handed over).
async fn record_scan(
    m: &Manager,
    s: &Session,
    lsim: &LidarSim,
    scene: &Scene,
    seed: u64,
    meta: &UploadMeta,
) -> (DetectionRecord, crate::sim::lidar::LidarScan) {
    let mut scan = lsim.simulate(scene, seed);
    let cloud = std::mem::take(&mut scan.cloud);
    let d = m
        .record_lidar(s, cloud, FrameMeta::default(), meta)
        .await
        .unwrap();
    (d, scan)
}

/// Where a scan's tags stand (the target, then the scene's further tags), x and y.
fn tags_xy(scan: &crate::sim::lidar::LidarScan) -> Vec<[f64; 2]> {
    std::iter::once(scan.target_xyz.unwrap())
        .chain(scan.more_tags_xyz.iter().copied())
        .map(|t| [t[0], t[1]])
        .collect()
}

/// The index of the point nearest `to`.
fn nearest(points: impl Iterator<Item = [f64; 2]>, to: [f64; 2]) -> usize {
    points
        .enumerate()
        .min_by(|a, b| dist(a.1, to).total_cmp(&dist(b.1, to)))
        .map(|(i, _)| i)
        .unwrap()
}

fn found_xy(d: &DetectionRecord) -> [f64; 2] {
    d.xy_m
        .unwrap_or_else(|| panic!("detection {} not found: {:?}", d.id, d.detail))
}

fn lidar_found(d: &DetectionRecord) -> &crate::lidar::LidarDetection {
    match &d.detail {
        DetectionDetail::Lidar(LidarOutcome::Found(b)) => b,
        other => panic!("detection {} is no found board: {other:?}", d.id),
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// How far a found board's centroid may lie from the board's centre: 4σ of the mean of its
/// points' ranges (each off by the head's range noise, σ / √points along the line of sight)
/// plus half a column across it (the board's edges fall between columns); measured up to 0.41
/// of it. The places lie metres apart, so a board found at another place, or a distractor,
/// fails.
fn board_bound(d: &crate::lidar::LidarDetection, lsim: &LidarSim) -> f64 {
    let column_rad = std::f64::consts::TAU / lsim.head.columns as f64;
    4.0 * lsim.range_noise_m / (d.points as f64).sqrt() + 0.5 * column_rad * d.x_m.hypot(d.y_m)
}

/// How far a radar fix may lie from the tag: 4σ of the Cramér–Rao bounds of its range and,
/// across the line of sight, its azimuth, from the frame's own SNR (measured up to 0.53 of it).
fn radar_bound(rsim: &RadarSim, truth: &crate::sim::radar::RadarTruth) -> f64 {
    let b = crate::sim::crb::tag_bounds(&rsim.config, truth).expect("a tag in the frame");
    4.0 * b.range_m.hypot(truth.range_m.unwrap() * b.azimuth_rad)
}

/// Six places, two frames and three scans each with explicit positions, then the solve, its
/// stored record, an exclusion, a lost position and the change notices on the way.
#[tokio::test]
async fn a_station_s_positions_solve_to_its_pose_and_an_exclusion_or_a_loss_changes_the_solve() {
    let b = bench("station").await;
    let m = &b.m;
    let (rsim, lsim, pose) = station();
    let s = m
        .create(CreateSession::new("eol-1", rsim.config.clone()))
        .await
        .unwrap();
    let mut events = m.subscribe();
    let places = [
        (3.5, -25.0),
        (3.5, 20.0),
        (6.0, -5.0),
        (6.0, 28.0),
        (9.0, -18.0),
        (9.0, 10.0),
    ];
    let hall = Hall::new(&pose, &places);
    let (mut worst_radar, mut worst_lidar) = (0f64, 0f64);
    for k in 0..places.len() {
        let scene = hall.tag_at(k);
        let k = k as i64;
        for f in 0..2 {
            let frame = rsim.simulate(&scene, 100 * k as u64 + f);
            let (truth, bound) = (frame.truth.xy_m.unwrap(), radar_bound(&rsim, &frame.truth));
            let t = f as f64 * 0.1;
            let d = m
                .record_radar(&s, frame.to_npy(), FrameMeta::default(), &at(Some(k), t))
                .await
                .unwrap();
            assert_eq!(
                (d.sensor, d.position, d.timestamp_s),
                (Sensor::Radar, Some(k), Some(t))
            );
            let e = dist(found_xy(&d), truth);
            assert!(e < bound, "radar at place {k}: {e} m off, over {bound} m");
            worst_radar = worst_radar.max(e / bound);
            assert!(m.region_maps(&s, d.id).await.unwrap().is_some());
        }
        for f in 0..3u64 {
            let (d, scan) = record_scan(
                m,
                &s,
                &lsim,
                &scene,
                1000 * k as u64 + f,
                &at(Some(k), f as f64 * 0.1),
            )
            .await;
            let truth = scan.target_xyz.unwrap();
            // Each scan is detected on the position's earlier scans too; pairing takes the
            // position's detections made on the most scans, so those are held to the bound (a
            // first scan alone may take the hall's sign for the board).
            if f == 2 {
                assert_eq!(lidar_found(&d).scans, 3);
                let (e, bound) = (
                    dist(found_xy(&d), [truth[0], truth[1]]),
                    board_bound(lidar_found(&d), &lsim),
                );
                assert!(e < bound, "board at place {k}: {e} m off, over {bound} m");
                worst_lidar = worst_lidar.max(e / bound);
            }
        }
    }
    // Frames came one at a time: one workspace served them all and is kept for the next.
    let slot = m.detectors.lock().unwrap()[&s.id].clone();
    assert_eq!(slot.spare.lock().unwrap().len(), 1);
    println!(
        "worst detection errors over their bounds: radar {worst_radar:.2}, LiDAR {worst_lidar:.2}"
    );
    let radar = m.detections(&s, Some(Sensor::Radar)).await.unwrap();
    assert!(radar.len() == 12 && radar.iter().all(|d| d.sensor == Sensor::Radar));
    assert_eq!(m.detections(&s, None).await.unwrap().len(), 30);
    let corr = m.correspondences(&s).await.unwrap();
    assert_eq!(
        corr.iter().map(|c| c.position).collect::<Vec<_>>(),
        [0, 1, 2, 3, 4, 5]
    );
    assert_eq!(m.correspondence(&s, 4, 0).await.unwrap(), corr[4]);
    for (k, tag, want) in [
        (9, 0, "no correspondence at position 9"),
        (4, 1, "no correspondence of tag 1 at position 4"),
    ] {
        let e = m.correspondence(&s, k, tag).await.unwrap_err();
        assert_eq!(
            (e.code(), e.to_string()),
            (ErrorCode::NotFound, want.into())
        );
    }

    let solved = m.solve(&s, &SolveOverrides::default()).await.unwrap();
    let terr = (solved.solution.x_m - pose.x).hypot(solved.solution.y_m - pose.y);
    let yaw_err = (solved.solution.yaw_rad - pose.yaw).abs();
    // A pair's residual is the board centroid's ≈ 4 mm rms (the radar's ≈ 1 mm), so six pairs
    // leave σ ≈ 4/√6 = 1.6 mm per axis: 6 mm is 3.7σ (4.5 mm measured). The yaw's σ ≈ 4 mm /
    // (√6 × 2.2 m, the places' rms distance from their centroid) = 0.043° overstates it, the
    // centroid's error lying mostly along the line of sight: 0.1°, the service doors' bound
    // for nine places (0.008° measured here).
    println!(
        "six places: pose off by {:.2} mm, {:.4}°",
        terr * 1e3,
        yaw_err.to_degrees()
    );
    assert!(
        terr < 0.006 && yaw_err < 0.1f64.to_radians(),
        "pose off by {:.2} mm, {:.4}°",
        terr * 1e3,
        yaw_err.to_degrees()
    );
    assert_eq!(
        (solved.positions.clone(), solved.tags.clone()),
        (vec![0, 1, 2, 3, 4, 5], vec![0; 6])
    );
    let lost = |v: &SolutionView| {
        let c = v
            .verdict
            .checks
            .iter()
            .find(|c| c.name == "positions_lost")
            .unwrap();
        (c.value, c.pass)
    };
    assert_eq!(lost(&solved), (Some(0.0), true));
    let latest = m.latest_solution(&s).await.unwrap().unwrap();
    assert_eq!(
        (latest.solution_id, latest.positions),
        (solved.solution_id, solved.positions.clone())
    );

    m.set_override(&s, 2, 0, Some(Override::Excluded))
        .await
        .unwrap();
    let without = m.solve(&s, &SolveOverrides::default()).await.unwrap();
    assert_eq!(without.positions, [0, 1, 3, 4, 5]);
    assert_ne!(without.solution_id, solved.solution_id);
    m.set_override(&s, 2, 0, None).await.unwrap();

    // Position 6's frames were dropped from a full queue: the solve still runs on the six,
    // and its verdict fails for the lost position.
    for sensor in [Sensor::Radar, Sensor::Lidar] {
        m.record_lost(&s, sensor, &at(Some(6), 0.0)).await.unwrap();
    }
    let short = m.solve(&s, &SolveOverrides::default()).await.unwrap();
    assert_eq!(short.positions.len(), 6);
    assert_eq!(lost(&short), (Some(1.0), false));
    assert!(!short.verdict.pass);

    // 30 + 2 detections, 2 override changes, 3 solutions.
    let mut kinds = HashMap::new();
    while let Ok(e) = events.try_recv() {
        assert_eq!(e.session_id, s.id);
        *kinds.entry(format!("{:?}", e.kind)).or_insert(0) += 1;
    }
    assert_eq!(
        (
            kinds["Detection"],
            kinds["Correspondence"],
            kinds["Solution"]
        ),
        (32, 2, 3),
        "{kinds:?}"
    );

    // Position 7: position 0's detections again, the radar's without their array responses
    // (as a store written before array self-calibration holds them).
    let of_0 = m.detections(&s, None).await.unwrap();
    for d in of_0.into_iter().filter(|d| d.position == Some(0)) {
        let mut detail = d.detail.clone();
        if let DetectionDetail::Radar(TagOutcome::Found(t)) = &mut detail {
            t.array_response = None;
        }
        let meta = at(Some(7), d.timestamp_s.unwrap());
        let new = new_detection(&s, d.sensor, &meta, d.xy_m, detail, d.frame.clone());
        m.store().add_detection(new).await.unwrap();
    }
    let calibrate = SolveOverrides {
        calibrate_array: Some(true),
        ..Default::default()
    };
    let e = m.solve(&s, &calibrate).await.unwrap_err();
    assert_eq!(e.code(), ErrorCode::DegeneratePairs);
    assert!(
        e.to_string()
            .starts_with("position 7: its radar detections carry no array response"),
        "{e}"
    );
    // One usable position cannot be solved: the answer says how many there were.
    for k in [0, 1, 2, 3, 4, 7] {
        m.set_override(&s, k, 0, Some(Override::Excluded))
            .await
            .unwrap();
    }
    let positions = m.correspondences(&s).await.unwrap().len();
    match m.solve(&s, &SolveOverrides::default()).await.unwrap_err() {
        SessionError::Unprocessable {
            code: ErrorCode::DegeneratePairs,
            detail: Some(detail),
            ..
        } => assert_eq!(
            detail,
            serde_json::json!({"usable_positions": 1, "positions": positions})
        ),
        other => panic!("{other:?}"),
    }

    // Positions 0 and 1 again without position numbers, still for 1.2 s each, 10 s apart:
    // two automatic positions, their overrides kept under their stops. An exclusion stored
    // under the bare number (as the number alone once keyed it) would follow the number to
    // whichever stop it names next: setting the stop's override clears it.
    let all = m.detections(&s, None).await.unwrap();
    for (stop, k) in [(0.0, 0), (10.0, 1)] {
        let of_k: Vec<&DetectionRecord> = all.iter().filter(|d| d.position == Some(k)).collect();
        for sensor in [Sensor::Radar, Sensor::Lidar] {
            let mine: Vec<&&DetectionRecord> = of_k.iter().filter(|d| d.sensor == sensor).collect();
            for i in 0..3 {
                // A position's LiDAR detection on all its scans (the first alone may be the
                // hall's sign).
                let d = match sensor {
                    Sensor::Radar => mine[i % mine.len()],
                    Sensor::Lidar => mine[mine.len() - 1],
                };
                let meta = at(None, 100.0 + stop + 0.6 * i as f64);
                let new =
                    new_detection(&s, sensor, &meta, d.xy_m, d.detail.clone(), d.frame.clone());
                m.store().add_detection(new).await.unwrap();
            }
        }
    }
    let automatic = |c: &[Correspondence]| -> Vec<Correspondence> {
        c.iter()
            .filter(|c| c.source == pairing::PairingSource::Automatic)
            .cloned()
            .collect()
    };
    let auto = automatic(&m.correspondences(&s).await.unwrap());
    assert_eq!(auto.len(), 2, "{auto:?}");
    let k = auto[0].position;
    m.store()
        .set_override(&s.id, k, 0, Some(Override::Excluded))
        .await
        .unwrap();
    assert!(automatic(&m.correspondences(&s).await.unwrap())[0].excluded);
    m.set_override(&s, k, 0, None).await.unwrap();
    let auto = automatic(&m.correspondences(&s).await.unwrap());
    assert!(!auto[0].excluded && !auto[1].excluded, "{auto:?}");
}

/// Scans without positions merge while they come within the merge window; the tag carried on
/// to another place within it ends the dwell at the scan that no longer shows it (the merge's
/// own test of the last found board), and the dwell goes on from there.
#[tokio::test]
async fn a_board_carried_away_within_a_dwell_is_found_where_it_went_and_its_dwell_goes_on() {
    let b = bench("carried").await;
    let m = &b.m;
    let (rsim, lsim, pose) = station();
    let s = m
        .create(CreateSession::new("eol-1", rsim.config.clone()))
        .await
        .unwrap();
    let hall = Hall::new(&pose, &[(5.0, -10.0), (5.0, 20.0)]);
    let (here, there) = (hall.tag_at(0), hall.tag_at(1));
    for f in 0..3u64 {
        let (d, _) = record_scan(m, &s, &lsim, &here, 10 + f, &at(None, 0.1 * f as f64)).await;
        assert_eq!(lidar_found(&d).scans, f as usize + 1);
    }
    let (d, scan) = record_scan(m, &s, &lsim, &there, 20, &at(None, 0.3)).await;
    let truth = scan.target_xyz.unwrap();
    let (e, bound) = (
        dist(found_xy(&d), [truth[0], truth[1]]),
        board_bound(lidar_found(&d), &lsim),
    );
    assert!(e < bound, "the carried board: {e} m off, over {bound} m");
    assert_eq!(lidar_found(&d).scans, 1);
    // The next scan there merges with it: the dwell went on from the restart.
    let (d, _) = record_scan(m, &s, &lsim, &there, 21, &at(None, 0.4)).await;
    assert_eq!(lidar_found(&d).scans, 2);
    m.delete(&s.id).await.unwrap();
    assert_eq!(m.dwell.held_points(), 0);
    let e = m.get(&s.id).await.unwrap_err();
    assert_eq!(e.code(), ErrorCode::NotFound);
}

/// Three tags carried to three placements: each frame gives every tag, each scan every board,
/// the nine pairs solve to the pose; a dwell without positions in which one tag other than its
/// first board's is carried on restarts from the scan that shows it at its new place.
#[tokio::test]
async fn three_tags_give_nine_pairs_and_boards_carried_on_restart_their_dwell() {
    use crate::experiment::several::Station;
    let b = bench("three").await;
    let m = &b.m;
    let st = Station::new(SceneKind::Open, 3);
    let lsim = Geometry::Station.lidar();
    let s = m
        .create(CreateSession::new("eol-1", st.sim.config.clone()))
        .await
        .unwrap();
    let boards = |d: &DetectionRecord| match &d.detail {
        DetectionDetail::LidarBoards(b) => b.boards.clone(),
        other => panic!("detection {} holds no boards: {other:?}", d.id),
    };
    // Every true board has a detected board within the bound, each detected on `scans` scans.
    let check_boards = |d: &DetectionRecord, scan: &crate::sim::lidar::LidarScan, scans: usize| {
        // A distractor may stand among them: pairing tells the tags' boards by their distances.
        let found = boards(d);
        assert!(found.len() >= 3, "{found:?}");
        for t in tags_xy(scan) {
            let b = &found[nearest(found.iter().map(|b| [b.x_m, b.y_m]), t)];
            let (e, bound) = (dist([b.x_m, b.y_m], t), board_bound(b, &lsim));
            assert!(e < bound, "a board {e} m off, over {bound} m");
            assert_eq!(b.scans, scans, "{b:?}");
        }
    };
    for p in 0..3 {
        let scene = st.scene(p, 7);
        let k = p as i64;
        for f in 0..2 {
            let frame = st.sim.simulate(&scene, 100 * p as u64 + f);
            let d = m
                .record_radar(
                    &s,
                    frame.to_npy(),
                    FrameMeta::default(),
                    &at(Some(k), f as f64 * 0.1),
                )
                .await
                .unwrap();
            let DetectionDetail::RadarTags(t) = &d.detail else {
                panic!("{:?}", d.detail)
            };
            assert!(d.xy_m.is_none());
            assert_eq!(t.tags.len(), 3);
            assert!(
                t.tags.iter().all(|o| matches!(o, TagOutcome::Found(_))),
                "{t:?}"
            );
            let maps = m.region_maps(&s, d.id).await.unwrap().unwrap();
            assert_eq!(
                serde_json::from_str::<Vec<serde_json::Value>>(&maps)
                    .unwrap()
                    .len(),
                3
            );
        }
        for f in 0..3u64 {
            let (d, scan) = record_scan(
                m,
                &s,
                &lsim,
                &scene,
                1000 * p as u64 + f,
                &at(Some(k), f as f64 * 0.1),
            )
            .await;
            check_boards(&d, &scan, f as usize + 1);
        }
    }
    let solved = m.solve(&s, &SolveOverrides::default()).await.unwrap();
    assert_eq!(solved.positions, [0, 0, 0, 1, 1, 1, 2, 2, 2]);
    let mut tags = solved.tags.clone();
    tags.sort();
    assert_eq!(tags, [0, 0, 0, 1, 1, 1, 2, 2, 2]);
    let terr = (solved.solution.x_m - st.truth.x_m).hypot(solved.solution.y_m - st.truth.y_m);
    let yaw_err = (solved.solution.yaw_rad - st.truth.yaw_rad).abs();
    // Nine pairs of ≈ 4 mm residual: σ ≈ 1.3 mm per axis and ≈ 0.022° in yaw (the places'
    // rms distance from their centroid 3.5 m); both bounds at 3.7σ, as for the service's doors.
    println!(
        "three tags: pose off by {:.2} mm, {:.4}°",
        terr * 1e3,
        yaw_err.to_degrees()
    );
    assert!(
        terr < 0.005 && yaw_err < 0.08f64.to_radians(),
        "pose off by {:.2} mm, {:.4}°",
        terr * 1e3,
        yaw_err.to_degrees()
    );

    // The dwell follows its first board; another carried on is seen in the merge instead,
    // which then restarts from the newest scan.
    let s2 = m
        .create(CreateSession::new("eol-1", st.sim.config.clone()))
        .await
        .unwrap();
    let here = st.scene(0, 7);
    let mut first = 0;
    for f in 0..2u64 {
        let (d, scan) = record_scan(m, &s2, &lsim, &here, 50 + f, &at(None, 0.1 * f as f64)).await;
        check_boards(&d, &scan, f as usize + 1);
        let lead = &boards(&d)[0];
        first = nearest(tags_xy(&scan).into_iter(), [lead.x_m, lead.y_m]);
    }
    let carried = if first == 2 { 1 } else { 2 };
    let mut moved = here.clone();
    moved.more_tags[carried - 1].position = st.places[1][carried];
    let (d, scan) = record_scan(m, &s2, &lsim, &moved, 60, &at(None, 0.2)).await;
    check_boards(&d, &scan, 1);
    let (d, scan) = record_scan(m, &s2, &lsim, &moved, 61, &at(None, 0.3)).await;
    check_boards(&d, &scan, 2);
}

/// A walked board moves between scans, so each is detected alone; its solve pairs by time and
/// refuses detections without one, counting them per sensor (a lost sample is no detection).
#[tokio::test]
async fn a_walked_session_detects_each_scan_alone_and_names_the_unstamped_detections() {
    let b = bench("walk").await;
    let m = &b.m;
    let (mut rsim, lsim, pose) = station();
    rsim.config.processing.max_radial_speed_mps = 1.5;
    let mut req = CreateSession::new("eol-1", rsim.config.clone());
    req.walk = Some(WalkConfig {
        scan_period_s: 0.1,
        options: Default::default(),
    });
    let s = m.create(req).await.unwrap();
    let scene = Hall::new(&pose, &[(5.0, 0.0)]).tag_at(0);
    for f in 0..2u64 {
        let (d, _) = record_scan(m, &s, &lsim, &scene, 70 + f, &at(None, 0.1 * f as f64)).await;
        assert_eq!(lidar_found(&d).scans, 1);
    }
    let (d, _) = record_scan(m, &s, &lsim, &scene, 72, &UploadMeta::default()).await;
    assert!(d.timestamp_s.is_none() && d.xy_m.is_some());
    m.record_lost(&s, Sensor::Radar, &UploadMeta::default())
        .await
        .unwrap();
    match m.solve(&s, &SolveOverrides::default()).await.unwrap_err() {
        SessionError::Unprocessable {
            code: ErrorCode::DegeneratePairs,
            message,
            detail: Some(detail),
        } => {
            assert!(
                message.contains("0 radar and 1 LiDAR detections have none"),
                "{message}"
            );
            assert_eq!(
                detail,
                serde_json::json!({"radar_unstamped": 0, "lidar_unstamped": 1})
            );
        }
        other => panic!("{other:?}"),
    }
}

/// What `create` refuses, each answer naming the field, and one step inside each limit taken.
#[tokio::test]
async fn a_session_is_refused_for_each_bad_field_and_taken_at_each_limit() {
    let b = bench("create").await;
    let m = &b.m;
    let ok = || CreateSession::new("eol-1", RadarConfig::paper());
    let refused = async |req: CreateSession, code: ErrorCode, part: &str| {
        let e = m.create(req).await.unwrap_err();
        assert_eq!(e.code(), code, "{e}");
        assert!(e.to_string().contains(part), "{e}");
    };
    refused(
        CreateSession {
            station: "eol 1".into(),
            ..ok()
        },
        ErrorCode::InvalidBody,
        "`station`",
    )
    .await;
    refused(
        CreateSession {
            vehicle: Some("V".repeat(129)),
            ..ok()
        },
        ErrorCode::InvalidBody,
        "`vehicle`",
    )
    .await;
    m.create(CreateSession {
        vehicle: Some("V".repeat(128)),
        ..ok()
    })
    .await
    .unwrap();
    refused(
        CreateSession {
            id: Some("s/1".into()),
            ..ok()
        },
        ErrorCode::InvalidBody,
        "`id`",
    )
    .await;
    let s = m
        .create(CreateSession {
            id: Some("s-1".into()),
            ..ok()
        })
        .await
        .unwrap();
    assert_eq!(s.id, "s-1");

    let with_tags = |n: usize| {
        let mut req = ok();
        let t = req.radar.tag().clone();
        req.radar.tags = (0..n)
            .map(|i| crate::radar::config::TagConfig {
                // f_m·T_r = 104.3 + 62.6·i: each at least 0.1 cycle from the clutter line,
                // their beat regions (120 kHz wide for 16 m) 120.4 kHz apart.
                modulation_hz: (104.3 + 62.6 * i as f64) / 520e-6,
                ..t.clone()
            })
            .collect();
        req
    };
    refused(
        with_tags(calib::associate::MAX_TAGS + 1),
        ErrorCode::InvalidConfig,
        "holds 7 tags",
    )
    .await;
    m.create(with_tags(calib::associate::MAX_TAGS))
        .await
        .unwrap();

    let walked = |speed: f64, tags: usize| {
        let mut req = with_tags(tags);
        req.radar.processing.max_radial_speed_mps = speed;
        req.walk = Some(WalkConfig {
            scan_period_s: 0.1,
            options: Default::default(),
        });
        req
    };
    refused(
        walked(0.0, 1),
        ErrorCode::InvalidConfig,
        "max_radial_speed_mps must allow",
    )
    .await;
    refused(
        walked(1.5, 2),
        ErrorCode::InvalidConfig,
        "one tag is walked at a time",
    )
    .await;
    m.create(walked(0.01, 1)).await.unwrap();
    let mut bad_walk = walked(1.5, 1);
    bad_walk.walk.as_mut().unwrap().scan_period_s = 0.0;
    refused(bad_walk, ErrorCode::InvalidConfig, "walk.scan_period_s").await;
    let mut bad_solver = ok();
    bad_solver.solver.inlier_threshold_m = -1.0;
    refused(bad_solver, ErrorCode::InvalidConfig, "solver.").await;
}

/// A later session takes the radar's array calibration from an earlier one of its station
/// that solved for it; any other source is refused with what is wrong with it.
#[tokio::test]
async fn an_array_calibration_comes_only_from_a_solved_session_of_the_same_station() {
    let b = bench("rx-from").await;
    let m = &b.m;
    let store = m.store();
    let from = |src: &str| CreateSession {
        rx_calibration_from: Some(src.into()),
        ..CreateSession::new("eol-1", RadarConfig::paper())
    };
    let refused = async |src: &str, part: &str| {
        let e = m.create(from(src)).await.unwrap_err();
        assert_eq!(e.code(), ErrorCode::InvalidBody, "{e}");
        let msg = e.to_string();
        assert!(
            msg.starts_with("rx_calibration_from: ") && msg.contains(part),
            "{msg}"
        );
    };
    let missing = "no session `src` of station `eol-1`";
    refused("src", missing).await;
    refused("a/b", "no session `a/b` of station `eol-1`").await;
    let other = m
        .create(CreateSession {
            id: Some("src".into()),
            ..CreateSession::new("eol-2", RadarConfig::paper())
        })
        .await
        .unwrap();
    refused("src", missing).await;
    m.delete(&other.id).await.unwrap();
    let src = m
        .create(CreateSession {
            id: Some("src".into()),
            ..CreateSession::new("eol-1", RadarConfig::paper())
        })
        .await
        .unwrap();
    refused("src", "session `src` has no solution").await;
    store
        .add_solution(&src.id, serde_json::json!({"x_m": 0.1}))
        .await
        .unwrap();
    refused("src", "no array self-calibration").await;
    let cal: Vec<_> = (0..8)
        .map(|i| crate::radar::config::RxCalibration {
            gain: 1.0 + 0.01 * i as f64,
            phase_rad: -0.02 * i as f64,
        })
        .collect();
    store
        .add_solution(
            &src.id,
            serde_json::json!({"array": {"rx_calibration": cal}}),
        )
        .await
        .unwrap();
    let later = m.create(from("src")).await.unwrap();
    assert_eq!(later.config.radar.rx_calibration, Some(cal));
}

/// A retry key names one upload: the same upload again is its first record, another upload
/// under it (other sensor, position, time or frame) is a conflict.
#[tokio::test]
async fn a_retry_key_used_for_another_upload_is_a_conflict() {
    let b = bench("conflict").await;
    let m = &b.m;
    let s = m
        .create(CreateSession::new("eol-1", RadarConfig::paper()))
        .await
        .unwrap();
    let scan = || PointCloud::new(vec![[6.0, 0.5, -0.3]; 40], None).unwrap();
    let meta = UploadMeta {
        idempotency_key: Some("k1".into()),
        ..at(Some(3), 2.5)
    };
    let frame = FrameMeta {
        bytes: 480,
        media_type: "application/x-npy".into(),
        dtype: Some("float32".into()),
        shape: vec![40, 3],
    };
    let first = m
        .record_lidar(&s, scan(), frame.clone(), &meta)
        .await
        .unwrap();
    let again = m
        .record_lidar(&s, scan(), frame.clone(), &meta)
        .await
        .unwrap();
    assert_eq!(again.id, first.id);
    let conflict = |r: Result<DetectionRecord, SessionError>| {
        let e = r.unwrap_err();
        assert_eq!(e.code(), ErrorCode::Conflict, "{e}");
        assert!(
            e.to_string().contains(&format!("detection {}", first.id)),
            "{e}"
        );
    };
    let moved = UploadMeta {
        position: Some(4),
        ..meta.clone()
    };
    conflict(m.record_lidar(&s, scan(), frame.clone(), &moved).await);
    let later = UploadMeta {
        timestamp_s: Some(2.6),
        ..meta.clone()
    };
    conflict(m.record_lidar(&s, scan(), frame.clone(), &later).await);
    let other_frame = FrameMeta {
        bytes: 481,
        ..frame.clone()
    };
    conflict(m.record_lidar(&s, scan(), other_frame, &meta).await);
    let radar = RadarConfig::paper();
    let zeros = NpyArray {
        shape: vec![
            radar.rx_antennas,
            radar.chirps_per_frame,
            radar.samples_per_chirp,
        ],
        data: crate::formats::npy::NpyData::I16(vec![
            0;
            radar.rx_antennas
                * radar.chirps_per_frame
                * radar.samples_per_chirp
        ]),
    };
    conflict(m.record_radar(&s, zeros, frame, &meta).await);
    assert_eq!(m.detections(&s, None).await.unwrap().len(), 1);
}

/// Closing stops the DSP pool, so queued work answers "unavailable" and nothing is stored;
/// ending the streams flips what live streams watch; subscribers are counted.
#[tokio::test]
async fn a_closed_manager_refuses_detections_and_ends_its_streams() {
    let b = bench("closed").await;
    let m = &b.m;
    let s = m
        .create(CreateSession::new("eol-1", RadarConfig::paper()))
        .await
        .unwrap();
    assert_eq!(m.session(&s.id).await.unwrap().station, "eol-1");
    let (closing, events) = (m.closing(), m.subscribe());
    assert_eq!(m.watchers(), 1);
    drop(events);
    assert_eq!(m.watchers(), 0);
    assert!(!*closing.borrow());
    m.end_streams();
    assert!(*closing.borrow());
    m.close();
    let scan = PointCloud::new(vec![[6.0, 0.5, -0.3]; 40], None).unwrap();
    let e = m
        .record_lidar(&s, scan, FrameMeta::default(), &at(Some(0), 0.0))
        .await
        .unwrap_err();
    assert_eq!(e.code(), ErrorCode::Unavailable);
    assert!(m.detections(&s, None).await.unwrap().is_empty());
}
