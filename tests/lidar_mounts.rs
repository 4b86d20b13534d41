//! The LiDAR fiducial on real mounts, with the default settings: mounts × sensor heights ×
//! heads × scenes × board poses, each cell a station scene (distractors, kerb or ramp) with the
//! board at a radar's height 0.3–0.8 m up, placed near, mid and far (1–12 m). Every dwell of
//! ten scans must give the board's centre within 2 cm in x, y — widened only by what the rings'
//! sampling of a tilted board makes unobservable — or a typed not-found where the simulator
//! says no ring crossed enough of the board, and never a distractor. As at a station, the
//! detector also has a dwell taken with the tag at another position (its scenery: what stood
//! still while the tag moved), and uses no other setting.
//!
//! `cargo test --test lidar_mounts -- --nocapture` prints the matrix.

use caltag::lidar::scenery::MOUNT_CLEARANCE_M;
use caltag::lidar::{LidarConfig, LidarOutcome, PointCloud, Scenery, detect_with_scenery};
use caltag::sim::lidar::{Head, LidarScan, LidarSim, Surface};
use caltag::sim::scenes::{Floor, Mount};
use caltag::sim::{Scene, SceneKind, Target};
use rand::{Rng, SeedableRng};
use std::fmt::Write as _;
use std::sync::Mutex;

const DWELL: usize = 10;

#[derive(Clone, Copy, Debug)]
enum MountKind {
    Tripod,
    LightStand,
    MastOnBase,
    HandHeld,
}

/// A cell's index, tally, failures, and failures without the scenery.
type CellResult = (usize, Tally, Vec<String>, Vec<String>);

#[derive(Default, Clone, Copy)]
struct Tally {
    found: usize,
    out_of_reach: usize,
    worst_mm: f64,
}

struct Cell {
    mount: MountKind,
    height: f64,
    head: usize,
    kind: SceneKind,
    posed: bool,
}

/// Where the rings cross the board relative to its centre: the visible centroid of a board
/// tilted by `tilt` lies `mean(δz)·tan(tilt)` from its centre along the board's normal, δz over
/// the rings crossing its full width (within 10% of the widest crossing: a ring leaving the
/// tilted, turned board partway across its top or bottom edge is a shorter chord, an edge). No detector can see past it (the board's edges fall
/// between rings), so it widens the bound.
fn sampling_offset(rings: &[Crossing], centre_z: f64, tilt: f64, size: f64) -> f64 {
    let widest = rings.iter().map(|r| r.u_max - r.u_min).fold(0.0, f64::max);
    let full: Vec<&Crossing> = rings
        .iter()
        .filter(|r| r.u_max - r.u_min >= (0.6 * size).max(0.9 * widest))
        .collect();
    let use_rings: Vec<&Crossing> = if full.is_empty() {
        rings.iter().collect()
    } else {
        full
    };
    let (sum, n) = use_rings.iter().fold((0.0, 0.0), |(s, n), r| {
        (s + r.z_sum - r.n * centre_z, n + r.n)
    });
    if n == 0.0 {
        0.0
    } else {
        (sum / n).abs() * tilt.abs().tan()
    }
}

/// One ring's crossing of the board over the dwell: its extent across the line of sight, and
/// its points' count and summed height.
struct Crossing {
    el: f64,
    u_min: f64,
    u_max: f64,
    n: f64,
    z_sum: f64,
}

fn crossings(scans: &[LidarScan]) -> Vec<Crossing> {
    let t = scans[0].target_xyz.unwrap();
    let los = [t[0] / t[0].hypot(t[1]), t[1] / t[0].hypot(t[1])];
    let mut rings: Vec<Crossing> = Vec::new();
    for s in scans {
        for (p, su) in s.cloud.points.iter().zip(&s.surfaces) {
            if *su != Surface::Target {
                continue;
            }
            let el = p[2].atan2(p[0].hypot(p[1]));
            let u = -p[0] * los[1] + p[1] * los[0];
            match rings.iter_mut().find(|r| (r.el - el).abs() < 1e-4) {
                Some(r) => {
                    r.u_min = r.u_min.min(u);
                    r.u_max = r.u_max.max(u);
                    r.n += 1.0;
                    r.z_sum += p[2];
                }
                None => rings.push(Crossing {
                    el,
                    u_min: u,
                    u_max: u,
                    n: 1.0,
                    z_sum: p[2],
                }),
            }
        }
    }
    rings
}

/// Whether some ring's crossing of the board covers at least 60% of its width: less, and the
/// board is out of reach (beyond the beams, hidden behind the bonnet or a distractor).
fn in_reach(rings: &[Crossing], size: f64) -> bool {
    rings.iter().any(|r| r.u_max - r.u_min >= 0.6 * size)
}

fn heads() -> [Head; 4] {
    [Head::vlp16(), Head::os1(32), Head::os1(64), Head::os1(128)]
}

#[test]
fn mounts_heights_heads_scenes_and_poses() {
    let mut cells = Vec::new();
    for mount in [
        MountKind::Tripod,
        MountKind::LightStand,
        MountKind::MastOnBase,
        MountKind::HandHeld,
    ] {
        for height in [0.5, 1.2, 1.8, 2.2] {
            for head in 0..4 {
                for kind in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered] {
                    for posed in [false, true] {
                        cells.push(Cell {
                            mount,
                            height,
                            head,
                            kind,
                            posed,
                        });
                    }
                }
            }
        }
    }
    let cfg = LidarConfig::default();
    let results: Mutex<Vec<CellResult>> = Mutex::new(Vec::new());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get());
    std::thread::scope(|s| {
        for _ in 0..threads {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= cells.len() {
                        break;
                    }
                    let (t, f, p) = run_cell(&cells[i], i as u64, &cfg);
                    results.lock().unwrap().push((i, t, f, p));
                }
            });
        }
    });
    let mut results = results.into_inner().unwrap();
    results.sort_by_key(|r| r.0);
    let mut failures = Vec::new();
    let mut plain = Vec::new();
    let mut table = String::from(
        "| mount | LiDAR height (m) | head | found of 3 placements (open, indoor, cluttered; facing, posed) | out of reach | worst error (mm) |\n|---|---|---|---|---|---|\n",
    );
    let names = heads().map(|h| h.name);
    for chunk in results.chunks(6) {
        let c = &cells[chunk[0].0];
        let found: Vec<String> = chunk.iter().map(|r| format!("{}/3", r.1.found)).collect();
        let oor: usize = chunk.iter().map(|r| r.1.out_of_reach).sum();
        let worst = chunk.iter().map(|r| r.1.worst_mm).fold(0.0, f64::max);
        let _ = writeln!(
            table,
            "| {:?} | {} | {} | {} | {oor}/18 | {worst:.1} |",
            c.mount,
            c.height,
            names[c.head],
            found.join(" "),
        );
        for r in chunk {
            failures.extend(r.2.iter().cloned());
            plain.extend(r.3.iter().cloned());
        }
    }
    println!("{table}");
    for f in &plain {
        println!("WITHOUT THE SCENERY: {f}");
    }
    println!(
        "without the scenery {} of {} placements fail; with it {}",
        plain.len(),
        cells.len() * 3,
        failures.len()
    );
    for f in &failures {
        println!("FAIL {f}");
    }
    assert!(
        failures.is_empty(),
        "{} of {} placements failed",
        failures.len(),
        cells.len() * 3
    );
}

fn run_cell(cell: &Cell, index: u64, cfg: &LidarConfig) -> (Tally, Vec<String>, Vec<String>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(0xce11 + index);
    let roof = cell.height >= 1.5;
    let head = heads()[cell.head].clone();
    let sim = if roof {
        LidarSim::roof(head, cell.height)
    } else {
        LidarSim {
            head,
            height_m: cell.height,
            ..LidarSim::default()
        }
    };
    // A bumper radar ahead of a roof LiDAR; beside a LiDAR on a stand or in the bumper.
    let radar = if roof { [2.0, -0.3] } else { [0.1, -0.3] };
    let mut tally = Tally::default();
    let mut failures = Vec::new();
    let mut plain = Vec::new();
    for (band, (r0, r1)) in [(1.0, 3.5), (3.5, 7.5), (7.5, 12.0)]
        .into_iter()
        .enumerate()
    {
        let seed = index * 10 + band as u64;
        let empty = Scene::preset(cell.kind, Target::None);
        let p = loop {
            let r: f64 = rng.random_range(r0..r1);
            let a: f64 = rng.random_range(-50f64..50.0).to_radians();
            let p = [r * a.cos(), r * a.sin()];
            if empty.is_clear(p, 0.7)
                && empty.has_clear_view([0.0, 0.0], p, 0.25)
                && empty.has_clear_view(radar, p, 0.25)
            {
                break p;
            }
        };
        let height = rng.random_range(0.3..0.8);
        let (tilt, turn) = if cell.posed {
            (
                rng.random_range(-20f64..20.0).to_radians(),
                rng.random_range(-30f64..30.0).to_radians(),
            )
        } else {
            (0.0, 0.0)
        };
        let phase = rng.random_range(0.0..std::f64::consts::TAU);
        let mount = match cell.mount {
            MountKind::Tripod => Mount::Tripod {
                leg_phase_rad: phase,
            },
            MountKind::LightStand => Mount::LightStand {
                leg_phase_rad: phase,
            },
            MountKind::MastOnBase => Mount::MastOnBase,
            MountKind::HandHeld => Mount::HandHeld {
                bearing_rad: rng.random_range(-45f64..45.0).to_radians(),
            },
        };
        let floor = if cell.posed {
            Floor {
                tilt_rad: rng.random_range(0.0..5f64.to_radians()),
                direction_rad: rng.random_range(0.0..std::f64::consts::TAU),
            }
        } else {
            Floor::default()
        };
        let scene = Scene::station(
            cell.kind,
            Target::tag(p[0], p[1]),
            height,
            &[[0.0, 0.0], radar],
            seed,
        )
        .with_mount(mount)
        .with_board_pose(tilt, turn)
        .with_floor(floor)
        .facing(radar);
        // The station's scenery: dwells with the tag carried to two other positions, clear of
        // the sight lines and as far from anything as its mount and holder need.
        let mut others: Vec<[f64; 2]> = Vec::new();
        while others.len() < 2 {
            let r: f64 = rng.random_range(1.0..12.0);
            let a: f64 = rng.random_range(-50f64..50.0).to_radians();
            let q = [r * a.cos(), r * a.sin()];
            if others
                .iter()
                .chain([&p])
                .all(|o| (q[0] - o[0]).hypot(q[1] - o[1]) > 2.0)
                && scene.is_clear(q, MOUNT_CLEARANCE_M)
                && scene.has_clear_view([0.0, 0.0], q, 0.25)
                && scene.has_clear_view(radar, q, 0.25)
            {
                others.push(q);
            }
        }
        let label = format!(
            "{:?} {} m {} {:?} tilt {:.0}° turn {:.0}°: board {:.2} m up at ({:.2}, {:.2})",
            cell.mount,
            cell.height,
            sim.head.name,
            cell.kind,
            tilt.to_degrees(),
            turn.to_degrees(),
            height,
            p[0],
            p[1]
        );
        if std::env::var("CALTAG_MATRIX_EXPLAIN").is_ok_and(|w| !label.contains(&w)) {
            continue;
        }
        let scans: Vec<LidarScan> = (0..DWELL as u64)
            .map(|k| sim.simulate(&scene, seed * 100 + k))
            .collect();
        let mut scenery = Scenery::new();
        for (j, q) in others.iter().enumerate() {
            let mut elsewhere = scene.clone();
            elsewhere.target = Target::tag(q[0], q[1]);
            let other: Vec<LidarScan> = (0..DWELL as u64)
                .map(|k| sim.simulate(&elsewhere, seed * 100 + 50 * (j as u64 + 1) + k))
                .collect();
            let moved = other[0].target_xyz.unwrap();
            assert!(scenery.add_dwell(
                other.iter().map(|s| s.cloud.points.iter().copied()),
                [moved[0], moved[1]],
            ));
        }
        let truth = scans[0].target_xyz.unwrap();
        let rings = crossings(&scans);
        let reach = in_reach(&rings, sim.board_size_m);
        let bound = 0.02 + sampling_offset(&rings, truth[2], tilt, sim.board_size_m);
        let cloud = PointCloud::merge(&scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>());
        if let Ok(want) = std::env::var("CALTAG_MATRIX_EXPLAIN")
            && label.contains(&want)
        {
            let (out, trace) = caltag::lidar::fiducial::detect_explained(
                &cloud,
                cfg,
                Some(&scenery),
                Some([truth[0], truth[1]]),
            );
            println!(
                "EXPLAIN {label}\n truth {truth:?}, {} rings on the board\n scene seed {seed}, board at {p:?} {height:?} m up, tilt {tilt:?} turn {turn:?} rad, {mount:?}, {floor:?}",
                scans[0].target_beams
            );
            for t in trace {
                println!("  {t}");
            }
            println!("  => {out:?}");
        }
        // Without the scenery too, to show what it changes; only its failures are reported.
        for with_scenery in [true, false] {
            let sc = with_scenery.then_some(&scenery);
            let failures = if with_scenery {
                &mut failures
            } else {
                &mut plain
            };
            match detect_with_scenery(&cloud, cfg, sc) {
                LidarOutcome::Found(d) => {
                    let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
                    if e <= bound {
                        if with_scenery {
                            tally.found += 1;
                            tally.worst_mm = tally.worst_mm.max(e * 1e3);
                        }
                    } else {
                        let what = scans[0]
                            .cloud
                            .points
                            .iter()
                            .zip(&scans[0].surfaces)
                            .min_by(|a, b| {
                                let da =
                                    (a.0[0] - d.x_m).hypot(a.0[1] - d.y_m) + (a.0[2] - d.z_m).abs();
                                let db =
                                    (b.0[0] - d.x_m).hypot(b.0[1] - d.y_m) + (b.0[2] - d.z_m).abs();
                                da.total_cmp(&db)
                            })
                            .map(|p| *p.1);
                        let what = match what {
                            Some(Surface::Distractor) => scene
                                .distractors
                                .iter()
                                .min_by(|a, b| {
                                    let d = |q: [f64; 2]| (q[0] - d.x_m).hypot(q[1] - d.y_m);
                                    d(a.position()).total_cmp(&d(b.position()))
                                })
                                .map(|k| format!("{k:?}")),
                            w => w.map(|w| format!("{w:?}")),
                        };
                        failures.push(format!(
                        "{label}: found {:.3} m off ({:.3}, {:.3}, z {:.2}: {what:?}; bound {:.3}; {} rings, {:?}, {} candidates; board {}in reach, {} of its rings in a scan)",
                        e, d.x_m, d.y_m, d.z_m, bound, d.rings, d.verdict, d.candidates,
                        if reach { "" } else { "out of " }, scans[0].target_beams
                    ));
                    }
                }
                LidarOutcome::NotFound(n) => {
                    if reach {
                        // What became of the board's own crossings, for the failure message.
                        let (_, trace) =
                            caltag::lidar::fiducial::detect_explained(&cloud, cfg, sc, None);
                        let mut mine = Vec::new();
                        let mut take = false;
                        for t in trace {
                            if let Some(rest) = t.strip_prefix("seed at (") {
                                let xy: Vec<f64> = rest
                                    .split([',', ' '])
                                    .filter_map(|v| v.parse().ok())
                                    .take(2)
                                    .collect();
                                take = xy.len() == 2
                                    && (xy[0] - truth[0]).hypot(xy[1] - truth[1]) < 0.3;
                                if take {
                                    mine.push(t);
                                }
                            } else if take {
                                mine.push(t);
                            }
                        }
                        failures.push(format!("{label}: not found ({n}); board's seeds: {mine:?}"));
                    } else if with_scenery {
                        tally.out_of_reach += 1;
                    }
                }
            }
        }
    }
    (tally, failures, plain)
}
