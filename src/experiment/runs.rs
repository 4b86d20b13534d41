use crate::calib::evaluate::{MeanStd, protocol};
use crate::calib::{Extrinsic, Pair, kabsch, wrap_pi};
use crate::lidar::fiducial::LidarVerdict;
use crate::lidar::{LidarConfig, LidarOutcome, PointCloud, detect as lidar_detect};
use crate::radar::corner::{CornerDetector, CornerOutcome, CornerWindow};
use crate::radar::{Cube, RadarConfig, TagDetector, TagOutcome};
use crate::sim::lidar::{Head, LidarSim};
use crate::sim::radar::cube_from_frame;
use crate::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::cell::RefCell;
use std::fmt::Write as _;
use std::rc::Rc;
use std::sync::atomic::{AtomicUsize, Ordering};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Fiducial {
    Tag,
    CornerReflector,
}

/// Where the sensors sit and what holds the fiducial.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Geometry {
    /// A vehicle at an end-of-line station: a 64-beam LiDAR on the roof 1.9 m up, the radar in
    /// the front bumper 2 m ahead of it, 0.3 m right, 0.5 m up; the fiducial on a photo tripod
    /// at the radar's height, among the station's distractors, kerb or ramp.
    #[default]
    Station,
    /// Both sensors side by side 1 m up (the radar 12 cm left of the LiDAR, 8 cm behind it), the
    /// fiducial on a thin mast at their height: a bench setup like the paper's.
    Bench,
}

/// Height of a bumper radar above the floor at [`Geometry::Station`] (m).
pub const STATION_RADAR_HEIGHT_M: f64 = 0.5;
/// Height of the roof LiDAR above the floor at [`Geometry::Station`] (m).
pub const STATION_LIDAR_HEIGHT_M: f64 = 1.9;

impl Geometry {
    /// The radar's pose in the LiDAR (scene) frame for a given yaw: the ground truth.
    pub fn radar_pose(self, yaw_rad: f64) -> Pose2 {
        match self {
            Geometry::Station => Pose2::new(2.0, -0.3, yaw_rad),
            Geometry::Bench => Pose2::new(-0.08, 0.12, yaw_rad),
        }
    }

    pub fn lidar(self) -> LidarSim {
        match self {
            Geometry::Station => LidarSim::roof(Head::os1(64), STATION_LIDAR_HEIGHT_M),
            Geometry::Bench => LidarSim::default(),
        }
    }

    /// The scene with `target`, its face turned to the radar; `seed` lays out a station.
    pub fn scene(self, kind: SceneKind, target: Target, radar: &Pose2, seed: u64) -> Scene {
        let facing = [radar.x, radar.y];
        match self {
            Geometry::Station => Scene::station(
                kind,
                target,
                STATION_RADAR_HEIGHT_M,
                &[[0.0, 0.0], facing],
                seed,
            ),
            Geometry::Bench => Scene::preset(kind, target),
        }
        .facing(facing)
    }
}

/// Settings shared by every experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    #[serde(default)]
    pub geometry: Geometry,
    pub seed: u64,
    /// Calibration runs (independent placements and noise) per configuration.
    pub trials: usize,
    /// LiDAR scans merged per position.
    pub dwell_scans: usize,
    /// Worker threads.
    pub threads: usize,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            geometry: Geometry::default(),
            seed: 1,
            trials: 10,
            dwell_scans: 5,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        }
    }
}

/// A position's raw material: where the fiducial truly is and what the sensors saw.
struct Capture {
    cube: Cube,
    lidar: Option<[f64; 2]>,
}

/// Rounds of nine positions on a 3 × 3 pattern in the radar's field of view (ranges
/// 3/7/11.5 m ± 1 m, azimuths −30/0/30° ± 10°), each clear of obstacles and in sight of both
/// sensors. Later rounds stand in for an operator re-placing the target after a failed one.
fn positions(empty: &Scene, radar: &Pose2, rounds: usize, rng: &mut impl Rng) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for _ in 0..rounds {
        for r in [3.0, 7.0, 11.5] {
            for a in [-30f64, 0.0, 30.0] {
                for _ in 0..1000 {
                    let rr = r + rng.random_range(-1.0..1.0);
                    let aa = (a + rng.random_range(-10.0..10.0)).to_radians();
                    let p = radar.to_scene([rr * aa.cos(), rr * aa.sin()]);
                    if empty.is_clear(p, 0.6)
                        && empty.has_clear_view([0.0, 0.0], p, 0.2)
                        && empty.has_clear_view([radar.x, radar.y], p, 0.2)
                    {
                        out.push(p);
                        break;
                    }
                }
            }
        }
    }
    out
}

/// Positions are captured on first use: a run that finds its nine valid pairs early never
/// simulates the spare positions.
struct Captures {
    kind: SceneKind,
    geometry: Geometry,
    fiducial: Fiducial,
    pose: Pose2,
    dwell: usize,
    seed: u64,
    positions: Vec<[f64; 2]>,
    done: RefCell<Vec<Option<Rc<Capture>>>>,
}

/// Valid pairs a run needs, as in the paper.
pub const PAIRS_PER_RUN: usize = 9;
/// Rounds of nine placements tried before a run is declared failed.
pub const ROUNDS: usize = 3;

impl Captures {
    fn new(
        kind: SceneKind,
        fiducial: Fiducial,
        radar_yaw: f64,
        settings: &Settings,
        seed: u64,
    ) -> (Captures, Extrinsic) {
        let pose = settings.geometry.radar_pose(radar_yaw);
        let truth = Extrinsic {
            x_m: pose.x,
            y_m: pose.y,
            yaw_rad: pose.yaw,
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let empty = settings.geometry.scene(kind, Target::None, &pose, seed);
        let positions = positions(&empty, &pose, ROUNDS, &mut rng);
        let n = positions.len();
        (
            Captures {
                kind,
                geometry: settings.geometry,
                fiducial,
                pose,
                dwell: settings.dwell_scans,
                seed,
                positions,
                done: RefCell::new(vec![None; n]),
            },
            truth,
        )
    }

    fn get(&self, k: usize) -> Rc<Capture> {
        if let Some(c) = &self.done.borrow()[k] {
            return c.clone();
        }
        let p = self.positions[k];
        let target = match self.fiducial {
            Fiducial::Tag => Target::tag(p[0], p[1]),
            Fiducial::CornerReflector => Target::corner(p[0], p[1]),
        };
        let s = self.seed.wrapping_mul(1000).wrapping_add(k as u64);
        let scene = self.geometry.scene(self.kind, target, &self.pose, s);
        let mut rsim = RadarSim::paper();
        rsim.pose = self.pose;
        let lsim = self.geometry.lidar();
        let lcfg = match self.fiducial {
            Fiducial::Tag => LidarConfig::default(),
            Fiducial::CornerReflector => LidarConfig::corner_reflector(lsim.trihedral_edge_m),
        };
        let frame = rsim.simulate(&scene, s);
        let scans: Vec<PointCloud> = (0..self.dwell)
            .map(|d| lsim.simulate(&scene, s * 37 + d as u64).cloud)
            .collect();
        // An ambiguous detection is no valid position: the operator, told so, places the
        // fiducial again (one of its candidates may be a look-alike).
        let lidar = match lidar_detect(&PointCloud::merge(&scans), &lcfg) {
            LidarOutcome::Found(d) if d.verdict == LidarVerdict::Good => Some([d.x_m, d.y_m]),
            LidarOutcome::Found(_) | LidarOutcome::NotFound(_) => None,
        };
        let c = Rc::new(Capture {
            cube: cube_from_frame(&frame),
            lidar,
        });
        self.done.borrow_mut()[k] = Some(c.clone());
        c
    }

    /// The first nine positions both sensors' detectors accept, in placement order.
    fn pairs(&self, method: RadarMethod<'_>, truth: &Extrinsic) -> Vec<Pair> {
        let mut out = Vec::new();
        for k in 0..self.positions.len() {
            let c = self.get(k);
            let Some(l) = c.lidar else { continue };
            if let Some(r) = radar_point(method, &c, l, truth) {
                out.push(Pair { radar: r, lidar: l });
                if out.len() == PAIRS_PER_RUN {
                    break;
                }
            }
        }
        out
    }
}

/// How the radar side of each capture is detected.
#[derive(Clone, Copy)]
enum RadarMethod<'a> {
    Tag(&'a TagDetector),
    /// Corner reflector with a window of (range width, azimuth width) around the position the
    /// coarse calibration predicts; the coarse calibration is the truth rotated by `yaw_error`.
    Corner(&'a CornerDetector, f64, f64, f64),
}

fn radar_point(
    method: RadarMethod<'_>,
    cap: &Capture,
    lidar: [f64; 2],
    truth: &Extrinsic,
) -> Option<[f64; 2]> {
    match method {
        RadarMethod::Tag(det) => match det.detect(&cap.cube, &mut det.workspace()).ok()? {
            TagOutcome::Found(d) => Some([d.x_m, d.y_m]),
            TagOutcome::NotFound(_) => None,
        },
        RadarMethod::Corner(det, rw, aw, yaw_error) => {
            let coarse = Extrinsic {
                yaw_rad: truth.yaw_rad + yaw_error,
                ..*truth
            };
            let q = coarse.apply_inverse(lidar);
            let w = CornerWindow {
                range_m: q[0].hypot(q[1]),
                azimuth_rad: q[1].atan2(q[0]),
                range_width_m: rw,
                azimuth_width_rad: aw,
            };
            match det.detect(&cap.cube, &w).ok()? {
                CornerOutcome::Found(d) => Some([d.x_m, d.y_m]),
                CornerOutcome::NotFound(_) => None,
            }
        }
    }
}

/// Outcome of one calibration run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    pub pairs: usize,
    pub train_rmse_m: f64,
    pub test_rmse_m: f64,
    pub translation_error_m: f64,
    pub yaw_error_rad: f64,
}

fn evaluate(pairs: &[Pair], truth: &Extrinsic, seed: u64) -> Option<RunResult> {
    if pairs.len() < PAIRS_PER_RUN {
        return None;
    }
    let p = protocol(pairs, 6, 50, seed).ok()?;
    let e = kabsch(pairs).ok()?;
    Some(RunResult {
        pairs: pairs.len(),
        train_rmse_m: p.train_rmse.mean,
        test_rmse_m: p.test_rmse.mean,
        translation_error_m: (e.x_m - truth.x_m).hypot(e.y_m - truth.y_m),
        yaw_error_rad: wrap_pi(e.yaw_rad - truth.yaw_rad).abs(),
    })
}

/// Summary over trials of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub label: String,
    pub runs: usize,
    /// Runs that could not collect nine valid pairs in three rounds of placements.
    pub failed_runs: usize,
    pub train_rmse_m: MeanStd,
    pub test_rmse_m: MeanStd,
    pub translation_error_m: MeanStd,
    pub yaw_error_deg: MeanStd,
    pub ms_per_detection: Option<f64>,
}

fn summarise(label: String, results: &[Option<RunResult>]) -> Summary {
    let ok: Vec<RunResult> = results.iter().flatten().copied().collect();
    let col = |f: fn(&RunResult) -> f64| MeanStd::of(&ok.iter().map(f).collect::<Vec<_>>());
    Summary {
        label,
        runs: results.len(),
        failed_runs: results.len() - ok.len(),
        train_rmse_m: col(|r| r.train_rmse_m),
        test_rmse_m: col(|r| r.test_rmse_m),
        translation_error_m: col(|r| r.translation_error_m),
        yaw_error_deg: col(|r| r.yaw_error_rad.to_degrees()),
        ms_per_detection: None,
    }
}

/// Runs `f(trial)` for every trial on the worker threads, in trial order, ticking `progress`.
fn par_trials<T: Send>(
    settings: &Settings,
    progress: &(dyn Fn() + Sync),
    f: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let next = AtomicUsize::new(0);
    let n = settings.trials;
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    let results = std::sync::Mutex::new(&mut slots);
    std::thread::scope(|s| {
        for _ in 0..settings.threads.max(1).min(n.max(1)) {
            s.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n {
                        break;
                    }
                    let v = f(i);
                    results.lock().expect("no worker panicked")[i] = Some(v);
                    progress();
                }
            });
        }
    });
    slots
        .into_iter()
        .map(|v| v.expect("every trial ran"))
        .collect()
}

fn seed_for(settings: &Settings, experiment: u64, config: u64, trial: usize) -> u64 {
    settings
        .seed
        .wrapping_mul(1_000_003)
        .wrapping_add(experiment * 100_000 + config * 1000 + trial as u64)
}

/// The paper's coarse-calibration error for the clutter experiment and its 5° × 10 cm window.
pub const CLUTTER_WINDOW: (f64, f64) = (0.10, 5.0);
pub const CLUTTER_COARSE_YAW_ERROR_DEG: f64 = 1.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClutterResult {
    pub settings: Settings,
    pub rows: Vec<Summary>,
}

/// The wide window of the paper's window experiment, also tried in the clutter experiment.
pub const WIDE_WINDOW: (f64, f64) = (2.0, 60.0);

/// Tag vs corner reflector (paper's 5° × 10 cm window, and 60° × 2 m) in the open, indoor and
/// cluttered scenes.
pub fn clutter(settings: &Settings, progress: &(dyn Fn() + Sync)) -> ClutterResult {
    let cfg = RadarConfig::paper();
    let tag = TagDetector::new(&cfg).expect("paper config is valid");
    let corner = CornerDetector::new(&cfg).expect("paper config is valid");
    let coarse = CLUTTER_COARSE_YAW_ERROR_DEG.to_radians();
    let mut rows = Vec::new();
    for (si, kind) in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered]
        .into_iter()
        .enumerate()
    {
        let res = par_trials(settings, progress, |t| {
            let seed = seed_for(settings, 1, si as u64, t);
            let (caps, truth) = Captures::new(kind, Fiducial::Tag, 0.0, settings, seed);
            evaluate(&caps.pairs(RadarMethod::Tag(&tag), &truth), &truth, seed)
        });
        rows.push(summarise(format!("{kind:?} / tag"), &res));
        let res = par_trials(settings, progress, |t| {
            let seed = seed_for(settings, 1, si as u64, t) + 7;
            let (caps, truth) = Captures::new(kind, Fiducial::CornerReflector, 0.0, settings, seed);
            [CLUTTER_WINDOW, WIDE_WINDOW].map(|(rw, aw)| {
                let m = RadarMethod::Corner(&corner, rw, aw.to_radians(), coarse);
                evaluate(&caps.pairs(m, &truth), &truth, seed)
            })
        });
        for (k, (rw, aw)) in [CLUTTER_WINDOW, WIDE_WINDOW].into_iter().enumerate() {
            let col: Vec<Option<RunResult>> = res.iter().map(|r| r[k]).collect();
            rows.push(summarise(
                format!("{kind:?} / corner reflector {aw:.0}° × {rw} m"),
                &col,
            ));
        }
    }
    ClutterResult {
        settings: settings.clone(),
        rows,
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RotationResult {
    pub settings: Settings,
    pub yaw_deg: Vec<f64>,
    pub tag: Vec<Summary>,
}

/// The tag with the radar turned 0/10/20/30° relative to the LiDAR (indoor scene).
pub fn rotation(settings: &Settings, progress: &(dyn Fn() + Sync)) -> RotationResult {
    let tag = TagDetector::new(&RadarConfig::paper()).expect("paper config is valid");
    let yaws = vec![0.0, 10.0, 20.0, 30.0];
    let rows = yaws
        .iter()
        .enumerate()
        .map(|(yi, &y)| {
            let res = par_trials(settings, progress, |t| {
                let seed = seed_for(settings, 2, yi as u64, t);
                let (caps, truth) = Captures::new(
                    SceneKind::Indoor,
                    Fiducial::Tag,
                    f64::to_radians(y),
                    settings,
                    seed,
                );
                evaluate(&caps.pairs(RadarMethod::Tag(&tag), &truth), &truth, seed)
            });
            summarise(format!("{y:.0}°"), &res)
        })
        .collect();
    RotationResult {
        settings: settings.clone(),
        yaw_deg: yaws,
        tag: rows,
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WindowResult {
    pub settings: Settings,
    pub angle_error_deg: Vec<f64>,
    /// One series per window: label "10° × 0.2 m" / "60° × 2 m".
    pub series: Vec<(String, Vec<Summary>)>,
}

/// Corner reflector (indoor scene) vs the coarse calibration's angle error, two windows.
pub fn window(settings: &Settings, progress: &(dyn Fn() + Sync)) -> WindowResult {
    let corner = CornerDetector::new(&RadarConfig::paper()).expect("paper config is valid");
    let errors: Vec<f64> = (0..=8).map(|k| k as f64 * 5.0).collect();
    let windows = [(0.2, 10.0), (2.0, 60.0)];
    let per_trial = par_trials(settings, progress, |t| {
        let seed = seed_for(settings, 3, 0, t);
        let (caps, truth) = Captures::new(
            SceneKind::Indoor,
            Fiducial::CornerReflector,
            0.0,
            settings,
            seed,
        );
        windows
            .iter()
            .map(|&(rw, aw)| {
                errors
                    .iter()
                    .map(|&e| {
                        let m =
                            RadarMethod::Corner(&corner, rw, f64::to_radians(aw), e.to_radians());
                        evaluate(&caps.pairs(m, &truth), &truth, seed)
                    })
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
    });
    let series = windows
        .iter()
        .enumerate()
        .map(|(wi, &(rw, aw))| {
            let rows = errors
                .iter()
                .enumerate()
                .map(|(ei, e)| {
                    summarise(
                        format!("{e:.0}°"),
                        &per_trial.iter().map(|t| t[wi][ei]).collect::<Vec<_>>(),
                    )
                })
                .collect();
            (format!("{aw:.0}° × {rw} m"), rows)
        })
        .collect();
    WindowResult {
        settings: settings.clone(),
        angle_error_deg: errors,
        series,
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResolutionResult {
    pub settings: Settings,
    pub range_grid_m: Vec<f64>,
    pub angle_grid_deg: Vec<f64>,
    /// Test RMSE vs range grid (angle grid 0.001°), with and without off-grid refinement.
    pub range_refined: Vec<Summary>,
    pub range_on_grid: Vec<Summary>,
    /// Test RMSE vs angle grid (range grid 0.005 m).
    pub angle_refined: Vec<Summary>,
    pub angle_on_grid: Vec<Summary>,
}

/// Tag calibration vs the MUSIC grids (indoor scene), with the time each detection costs.
pub fn resolution(settings: &Settings, progress: &(dyn Fn() + Sync)) -> ResolutionResult {
    let range_grid: Vec<f64> = vec![0.005, 0.01, 0.02, 0.04, 0.06, 0.1];
    let angle_grid: Vec<f64> = vec![0.001, 0.01, 0.1, 0.25, 0.5, 1.0, 2.0];
    let mut configs: Vec<(usize, RadarConfig)> = Vec::new();
    for refine in [true, false] {
        for &g in &range_grid {
            let mut c = RadarConfig::paper();
            c.processing.music_range_grid_m = g;
            c.processing.music_angle_grid_rad = 0.001f64.to_radians();
            c.processing.off_grid_refinement = refine;
            configs.push((0, c));
        }
        for &g in &angle_grid {
            let mut c = RadarConfig::paper();
            c.processing.music_range_grid_m = 0.005;
            c.processing.music_angle_grid_rad = g.to_radians();
            c.processing.off_grid_refinement = refine;
            configs.push((1, c));
        }
    }
    let detectors: Vec<TagDetector> = configs
        .iter()
        .map(|(_, c)| TagDetector::new(c).expect("valid grid"))
        .collect();
    let per_trial = par_trials(settings, progress, |t| {
        let seed = seed_for(settings, 4, 0, t);
        let (caps, truth) = Captures::new(SceneKind::Indoor, Fiducial::Tag, 0.0, settings, seed);
        detectors
            .iter()
            .map(|d| {
                for k in 0..PAIRS_PER_RUN {
                    caps.get(k);
                }
                let start = std::time::Instant::now();
                let pairs = caps.pairs(RadarMethod::Tag(d), &truth);
                let ms = start.elapsed().as_secs_f64() * 1e3 / pairs.len().max(1) as f64;
                (evaluate(&pairs, &truth, seed), ms)
            })
            .collect::<Vec<_>>()
    });
    let column = |k: usize, label: String| {
        let mut s = summarise(label, &per_trial.iter().map(|t| t[k].0).collect::<Vec<_>>());
        s.ms_per_detection =
            Some(per_trial.iter().map(|t| t[k].1).sum::<f64>() / per_trial.len().max(1) as f64);
        s
    };
    let (nr, na) = (range_grid.len(), angle_grid.len());
    let block = nr + na;
    let range_refined = (0..nr)
        .map(|i| column(i, format!("{} m", range_grid[i])))
        .collect();
    let angle_refined = (0..na)
        .map(|i| column(nr + i, format!("{}°", angle_grid[i])))
        .collect();
    let range_on_grid = (0..nr)
        .map(|i| column(block + i, format!("{} m", range_grid[i])))
        .collect();
    let angle_on_grid = (0..na)
        .map(|i| column(block + nr + i, format!("{}°", angle_grid[i])))
        .collect();
    ResolutionResult {
        settings: settings.clone(),
        range_grid_m: range_grid,
        angle_grid_deg: angle_grid,
        range_refined,
        range_on_grid,
        angle_refined,
        angle_on_grid,
    }
}

/// Receiver errors of the array experiment's uncalibrated radar (rms phase, rms gain).
pub const ARRAY_ERRORS: (f64, f64) = (3.0, 0.3);

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArrayResult {
    pub settings: Settings,
    pub rows: Vec<Summary>,
    /// Trials of each geometry in which the self-calibration chose the full fit.
    pub full_chosen_wide: usize,
    pub full_chosen_narrow: usize,
}

/// One geometry's runs of an array trial: plain, self-calibrated, whether the full fit was
/// chosen.
type ArrayRun = (Option<RunResult>, Option<RunResult>, bool);

/// Places of the array experiment: `n` azimuths evenly over ±`span_deg` of the radar's
/// boresight, ranges 3–10 m interleaved, each nudged outwards until clear and in view.
fn fan(empty: &Scene, radar: &Pose2, n: usize, span_deg: f64) -> Vec<[f64; 2]> {
    crate::sim::scenes::fan(n, span_deg)
        .into_iter()
        .map(|(az, mut r)| {
            let mut p = radar.to_scene([r * az.cos(), r * az.sin()]);
            while !(empty.is_clear(p, 0.6)
                && empty.has_clear_view([0.0, 0.0], p, 0.2)
                && empty.has_clear_view([radar.x, radar.y], p, 0.2))
                && r < 14.0
            {
                r += 0.25;
                p = radar.to_scene([r * az.cos(), r * az.sin()]);
            }
            p
        })
        .collect()
}

/// One trial of the array experiment: the radar's receivers drawn from hardware `seed`, the
/// tag at the fan's places in the open scene; returns, per geometry (wide, narrow), the plain
/// and the self-calibrated runs and whether the full fit was chosen.
fn array_trial(settings: &Settings, seed: u64, errors: (f64, f64)) -> [ArrayRun; 2] {
    use crate::calib::array::{ArrayModel, ArrayPair};
    let pose = settings.geometry.radar_pose(0.0);
    let truth = Extrinsic {
        x_m: pose.x,
        y_m: pose.y,
        yaw_rad: pose.yaw,
    };
    let mut rsim = RadarSim::paper();
    rsim.pose = pose;
    rsim.rx_phase_std_rad = errors.0.to_radians();
    rsim.rx_gain_std_db = errors.1;
    rsim.hardware_seed = seed;
    let det = TagDetector::new(&rsim.config).expect("paper config is valid");
    let lsim = settings.geometry.lidar();
    let empty = settings
        .geometry
        .scene(SceneKind::Open, Target::None, &pose, seed);
    let mut opt = crate::calib::SolveOptions {
        method: crate::calib::Method::Robust,
        ..Default::default()
    };
    opt.noise.sigma_range_m = 0.0002;
    opt.noise.sigma_lidar_m = 0.00225;
    let run = |n: usize, span: f64, salt: u64| {
        let mut pairs = Vec::new();
        for (k, p) in fan(&empty, &pose, n, span).into_iter().enumerate() {
            let s = seed.wrapping_mul(1000).wrapping_add(salt + k as u64);
            let scene = settings
                .geometry
                .scene(SceneKind::Open, Target::tag(p[0], p[1]), &pose, s);
            let frame = rsim.simulate(&scene, s);
            let Ok(TagOutcome::Found(d)) =
                det.detect(&cube_from_frame(&frame), &mut det.workspace())
            else {
                continue;
            };
            let scans: Vec<PointCloud> = (0..settings.dwell_scans)
                .map(|j| lsim.simulate(&scene, s * 37 + j as u64).cloud)
                .collect();
            let LidarOutcome::Found(l) =
                lidar_detect(&PointCloud::merge(&scans), &LidarConfig::default())
            else {
                continue;
            };
            // An ambiguous board is no valid position: the operator places the tag again.
            if l.verdict != LidarVerdict::Good {
                continue;
            }
            if let Some(response) = d.array_response {
                pairs.push(ArrayPair {
                    pair: Pair {
                        radar: [d.x_m, d.y_m],
                        lidar: [l.x_m, l.y_m],
                    },
                    response: *response,
                });
            }
        }
        let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
        // The paper's protocol over the solve's inliers (6 to train; fewer when the narrow
        // fan lost places, always leaving 2 to test).
        let judge = |sol: &crate::calib::Solution, pairs: &[Pair]| {
            let inliers: Vec<Pair> = sol.inliers.iter().map(|&i| pairs[i]).collect();
            let train = 6.min(inliers.len().saturating_sub(2));
            let p = protocol(&inliers, train, 50, seed).ok()?;
            Some(RunResult {
                pairs: inliers.len(),
                train_rmse_m: p.train_rmse.mean,
                test_rmse_m: p.test_rmse.mean,
                translation_error_m: (sol.x_m - truth.x_m).hypot(sol.y_m - truth.y_m),
                yaw_error_rad: wrap_pi(sol.yaw_rad - truth.yaw_rad).abs(),
            })
        };
        let before = crate::calib::solve(&plain, &opt)
            .ok()
            .and_then(|s| judge(&s, &plain));
        let with = crate::calib::SolveOptions {
            calibrate_array: true,
            ..opt.clone()
        };
        let after = crate::calib::solve_with_array(&pairs, None, &with).ok();
        let full = after
            .as_ref()
            .and_then(|s| s.array.as_ref())
            .is_some_and(|a| a.chosen == ArrayModel::Full);
        let after = after.and_then(|s| {
            let a = s.array.as_ref()?;
            let rederived = crate::calib::array::rederived(&pairs, &a.azimuths_rad);
            judge(&s, &rederived)
        });
        (before, after, full)
    };
    [run(18, 55.0, 0), run(9, 20.0, 500)]
}

/// An uncalibrated radar (receivers off by [`ARRAY_ERRORS`]), with and without array
/// self-calibration, over wide (18 places, ±55°) and narrow (9 places, ±20°) geometry, beside
/// the same radar with ideal receivers.
pub fn array(settings: &Settings, progress: &(dyn Fn() + Sync)) -> ArrayResult {
    let ideal = par_trials(settings, progress, |t| {
        array_trial(settings, seed_for(settings, 5, 0, t), (0.0, 0.0))
    });
    let bad = par_trials(settings, progress, |t| {
        array_trial(settings, seed_for(settings, 5, 1, t), ARRAY_ERRORS)
    });
    let col = |v: &[[ArrayRun; 2]], g: usize, after: bool| {
        v.iter()
            .map(|r| if after { r[g].1 } else { r[g].0 })
            .collect::<Vec<_>>()
    };
    let (ph, db) = ARRAY_ERRORS;
    let rows = vec![
        summarise(
            "ideal receivers, 18 places ±55° / plain".into(),
            &col(&ideal, 0, false),
        ),
        summarise(
            "ideal receivers, 18 places ±55° / self-calibrated".into(),
            &col(&ideal, 0, true),
        ),
        summarise(
            format!("{ph}° / {db} dB rms, 18 places ±55° / plain"),
            &col(&bad, 0, false),
        ),
        summarise(
            format!("{ph}° / {db} dB rms, 18 places ±55° / self-calibrated"),
            &col(&bad, 0, true),
        ),
        summarise(
            format!("{ph}° / {db} dB rms, 9 places ±20° / plain"),
            &col(&bad, 1, false),
        ),
        summarise(
            format!("{ph}° / {db} dB rms, 9 places ±20° / self-calibrated"),
            &col(&bad, 1, true),
        ),
    ];
    ArrayResult {
        settings: settings.clone(),
        rows,
        full_chosen_wide: bad.iter().filter(|r| r[0].2).count(),
        full_chosen_narrow: bad.iter().filter(|r| r[1].2).count(),
    }
}

/// Progress ticks each experiment makes, for a progress bar.
pub fn ticks(name: &str, settings: &Settings) -> usize {
    match name {
        "clutter" => 6 * settings.trials,
        "rotation" => 4 * settings.trials,
        "window" | "resolution" => settings.trials,
        "array" => 2 * settings.trials,
        "procedures" => 3 * settings.trials,
        _ => 0,
    }
}

fn cm(m: &MeanStd) -> String {
    format!("{:.2} ± {:.2}", m.mean * 100.0, m.std * 100.0)
}

/// Markdown table of summaries, RMSE and errors in centimetres.
pub fn markdown_table(title: &str, first: &str, rows: &[Summary]) -> String {
    let mut s = format!(
        "### {title}\n\n| {first} | train RMSE (cm) | test RMSE (cm) | translation error (cm) | yaw error (°) | failed runs |"
    );
    let timed = rows.iter().any(|r| r.ms_per_detection.is_some());
    if timed {
        s.push_str(" ms / detection |");
    }
    s.push_str("\n|---|---|---|---|---|---|");
    if timed {
        s.push_str("---|");
    }
    s.push('\n');
    for r in rows {
        if r.failed_runs == r.runs {
            let _ = write!(
                s,
                "| {} | — | — | — | — | {}/{} |",
                r.label, r.failed_runs, r.runs
            );
            if timed {
                s.push_str(" — |");
            }
            s.push('\n');
            continue;
        }
        let _ = write!(
            s,
            "| {} | {} | {} | {} | {:.3} ± {:.3} | {}/{} |",
            r.label,
            cm(&r.train_rmse_m),
            cm(&r.test_rmse_m),
            cm(&r.translation_error_m),
            r.yaw_error_deg.mean,
            r.yaw_error_deg.std,
            r.failed_runs,
            r.runs
        );
        if let Some(ms) = r.ms_per_detection {
            let _ = write!(s, " {ms:.2} |");
        }
        s.push('\n');
    }
    s
}

/// The station's time model for the procedures (s): carrying a tripod (or the pole) to its next
/// place and setting it down, and holding a placement still (the 1 s pairing dwell, a radar
/// frame and a 5-scan LiDAR dwell, with margin).
pub const CARRY_S: f64 = 10.0;
pub const HOLD_S: f64 = 3.0;
/// The walk's length (s).
pub const WALK_S: f64 = 30.0;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ProceduresResult {
    pub settings: Settings,
    pub rows: Vec<Summary>,
    /// Time at the station per procedure, by the model above (s), beside `rows`.
    pub station_time_s: Vec<f64>,
}

/// Three ways to collect the pairs at the cluttered station: one tag carried to nine places
/// (the paper's), three tags at three placements (nine tripod moves, three holds), and the tag
/// walked for 30 s (the LiDAR clock 40 ms ahead, estimated). Accuracy over `trials` runs each;
/// time at the station by [`CARRY_S`], [`HOLD_S`] and [`WALK_S`].
pub fn procedures(settings: &Settings, progress: &(dyn Fn() + Sync)) -> ProceduresResult {
    let cfg = RadarConfig::paper();
    let tag = TagDetector::new(&cfg).expect("paper config is valid");
    let kind = SceneKind::Cluttered;
    let nine = par_trials(settings, progress, |t| {
        let seed = seed_for(settings, 6, 0, t);
        let (caps, truth) = Captures::new(kind, Fiducial::Tag, 0.0, settings, seed);
        evaluate(&caps.pairs(RadarMethod::Tag(&tag), &truth), &truth, seed)
    });
    let three = par_trials(settings, progress, |t| {
        let seed = seed_for(settings, 6, 1, t);
        let st = super::several::Station::new(kind, seed);
        let pairs: Option<Vec<Pair>> = (0..3)
            .map(|p| st.placement_pairs(p, seed * 100 + p as u64).ok())
            .collect::<Option<Vec<Vec<Pair>>>>()
            .map(|v| v.concat());
        pairs.and_then(|p| evaluate(&p, &st.truth, seed))
    });
    let walked = par_trials(settings, progress, |t| {
        let seed = seed_for(settings, 6, 2, t);
        let st = super::walk::station(kind, seed);
        let rec = super::walk::record(&st, 0.04, seed);
        let (_, pairs) = crate::calib::walk::walk_pairs(
            &rec.radar,
            &rec.lidar,
            &crate::calib::walk::WalkOptions::default(),
        )
        .ok()?;
        evaluate(&pairs, &st.truth, seed)
    });
    ProceduresResult {
        settings: settings.clone(),
        rows: vec![
            summarise("1 tag × 9 placements".into(), &nine),
            summarise("3 tags × 3 placements".into(), &three),
            summarise("1 tag walked for 30 s".into(), &walked),
        ],
        station_time_s: vec![
            9.0 * (CARRY_S + HOLD_S),
            9.0 * CARRY_S + 3.0 * HOLD_S,
            CARRY_S + WALK_S,
        ],
    }
}
