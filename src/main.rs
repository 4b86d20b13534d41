//! The `caltag` command line.

use anyhow::{Context, Result, bail};
use caltag::calib::array::ArrayPair;
use caltag::calib::{Method, Pair, SolveOptions};
use caltag::experiment::{Geometry, Settings};
use caltag::formats::{npy, pcd};
use caltag::lidar::{LidarConfig, LidarOutcome, PointCloud};
use caltag::radar::array::ArrayResponse;
use caltag::radar::corner::{CornerDetector, CornerOutcome, CornerWindow};
use caltag::radar::{Cube, RadarConfig, TagDetector, TagOutcome};
use caltag::sim::lidar::{Head, LidarSim};
use caltag::sim::{Noise, OutputDtype, Pose2, RadarSim, Scene, SceneKind, Target};
use clap::builder::TypedValueParser;
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit statuses: 0 done (a fiducial found), 1 bad input or a failure (one line on stderr
/// naming it), 2 a usage error (an unknown flag, a missing or malformed argument: clap's
/// message and usage), 3 the input was fine but no fiducial was found.
const EXIT_NOT_FOUND: u8 = 3;

#[derive(Parser)]
#[command(
    name = "caltag",
    version,
    about = "Radar–LiDAR calibration with backscatter tags"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Detect a fiducial in a sensor frame and print it as JSON.
    Detect {
        #[command(subcommand)]
        sensor: DetectSensor,
    },
    /// Run the calibration service (HTTP) on its embedded store.
    #[cfg(feature = "service")]
    Serve {
        /// TOML config file; `CALTAG_*` environment variables and these flags override it.
        #[arg(long)]
        config: Option<PathBuf>,
        #[command(flatten)]
        flags: ServeFlags,
    },
    /// Solve the extrinsic from radar/LiDAR pairs (JSON).
    Solve {
        /// Pairs (JSON): a list of {"radar": DETECTION, "lidar": DETECTION}, each as `detect`
        /// prints it or just x_m/y_m (range_m/azimuth_rad on the radar side).
        pairs: PathBuf,
        /// Solver options (JSON: method, inlier_threshold_m, noise, estimate_range_bias, ...).
        #[arg(long)]
        options: Option<PathBuf>,
        /// Overrides the options' method.
        #[arg(long, value_enum)]
        method: Option<SolveMethod>,
        /// Estimate the radar's receiver gains and phases too, from the radar detections'
        /// `array_response` (as `detect` prints them); prints `array.rx_calibration` to paste.
        #[arg(long)]
        calibrate_array: bool,
        /// The radar config the detections were made with: its `rx_calibration` (the factory
        /// calibration) is the prior, and the printed calibration includes it.
        #[arg(long)]
        radar_config: Option<PathBuf>,
    },
    /// Calibrate from a ROS 2 recording (a rosbag2 folder of .mcap or .db3 files, or one .mcap):
    /// radar cubes as std_msgs/msg/Int16MultiArray (or Float32MultiArray) with layout.dim
    /// labelled antennas, chirps, samples; LiDAR scans as sensor_msgs/msg/PointCloud2.
    /// Positions by stillness, as the service pairs uploads without a position.
    #[cfg(feature = "service")]
    Calibrate {
        /// A rosbag2 folder, or one .mcap or .db3 file.
        recording: PathBuf,
        /// The radar's config (JSON), as for a session.
        #[arg(long)]
        radar_config: PathBuf,
        /// The LiDAR fiducial settings (JSON); the defaults otherwise.
        #[arg(long)]
        lidar_config: Option<PathBuf>,
        /// The radar topic; found by type when there is one.
        #[arg(long)]
        radar_topic: Option<String>,
        /// The LiDAR topic; found by type when there is one.
        #[arg(long)]
        lidar_topic: Option<String>,
        /// Solve options (JSON, as an HTTP solve's body: method, noise, calibrate_array, ...).
        #[arg(long)]
        options: Option<PathBuf>,
    },
    /// Send a recording's radar cubes and LiDAR scans into a live session, losing nothing:
    /// over HTTP (each upload acknowledged, retried with its Idempotency-Key) or Zenoh (blocking
    /// congestion control, each detection awaited).
    #[cfg(feature = "service")]
    Replay {
        /// A rosbag2 folder, or one .mcap or .db3 file.
        recording: PathBuf,
        /// The service's base URL, e.g. http://127.0.0.1:8080 (with --session).
        #[arg(long, conflicts_with = "zenoh", requires = "session")]
        http: Option<String>,
        /// The session id (HTTP).
        #[arg(long)]
        session: Option<String>,
        /// A station's bearer token (HTTP).
        #[arg(long)]
        token: Option<String>,
        /// A Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447 (with --key).
        #[arg(long, requires = "key")]
        zenoh: Option<String>,
        /// The session's key, caltag/<station>/<session> (Zenoh).
        #[arg(long)]
        key: Option<String>,
        /// 1 for the recording's pace, N for N times faster, max for as fast as acknowledged.
        #[arg(long, default_value = "1")]
        rate: String,
        /// The radar topic; found by type when there is one.
        #[arg(long)]
        radar_topic: Option<String>,
        /// The LiDAR topic; found by type when there is one.
        #[arg(long)]
        lidar_topic: Option<String>,
    },
    /// Reproduce the paper's experiments on the simulator.
    Experiment {
        /// Which experiment (all runs every one).
        #[arg(value_enum)]
        which: ExperimentKind,
        /// Folder for the results: NAME.json, NAME.md and the NAME.png / NAME.svg chart.
        #[arg(long)]
        out: PathBuf,
        /// First seed of the simulated runs.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Calibration runs per configuration.
        #[arg(long, default_value_t = 10)]
        trials: usize,
        /// Where the sensors sit and what holds the fiducial.
        #[arg(long, value_enum, default_value_t = GeometryArg::Station)]
        geometry: GeometryArg,
    },
    /// Demo on simulated data: tag vs corner reflector in the open, indoor and cluttered scenes.
    Demo {
        /// Calibrations per scene and fiducial.
        #[arg(long, default_value_t = 20)]
        trials: u64,
        /// First seed of the simulated runs.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Where the sensors sit and what holds the fiducial.
        #[arg(long, value_enum, default_value_t = GeometryArg::Station)]
        geometry: GeometryArg,
    },
    /// Write a simulated sensor frame.
    Simulate {
        #[command(subcommand)]
        sensor: SimulateSensor,
    },
    /// Time a pipeline on this machine (median per stage, as JSON).
    Bench {
        #[command(subcommand)]
        what: BenchWhat,
    },
}

/// Where the sensors sit and what holds the fiducial in simulated runs.
#[derive(Clone, Copy, ValueEnum)]
enum GeometryArg {
    /// Roof LiDAR 1.9 m up, bumper radar 2 m ahead and 0.5 m up, the fiducial on a photo tripod
    /// at the radar's height in a station with distractors.
    Station,
    /// Both sensors side by side 1 m up, the fiducial on a thin mast at their height.
    Bench,
}

impl From<GeometryArg> for Geometry {
    fn from(g: GeometryArg) -> Self {
        match g {
            GeometryArg::Station => Geometry::Station,
            GeometryArg::Bench => Geometry::Bench,
        }
    }
}

#[derive(Subcommand)]
enum BenchWhat {
    /// The tag pipeline on a frame (default: a simulated paper-size frame, tag at 7 m), per
    /// stage and whole, with one real FFT of every chirp as the floor, one thread.
    Radar {
        /// A radar cube (.npy); its config with --config.
        frame: Option<PathBuf>,
        /// Radar config (JSON) of --frame; the paper's radar when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Rounds per stage (the medians are over these).
        #[arg(long, default_value_t = 200)]
        iterations: usize,
    },
}

#[derive(Subcommand)]
enum DetectSensor {
    /// Find the tag (or, with --window, a corner reflector) in a radar cube (.npy).
    Radar {
        /// The radar cube (.npy: rx × chirps × samples, int16, float or complex).
        frame: PathBuf,
        /// Radar config (JSON); the paper's radar when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Corner-reflector mode: RANGE_M,AZIMUTH_DEG,RANGE_WIDTH_M,AZIMUTH_WIDTH_DEG.
        #[arg(long, value_parser = parse_window)]
        window: Option<CornerWindow>,
    },
    /// Find the fiducial in a LiDAR scan (.pcd or N×3/N×4 .npy); several scans are merged.
    Lidar {
        /// One or more scans of one dwell (.pcd ascii/binary/binary_compressed, or .npy).
        #[arg(required = true)]
        scans: Vec<PathBuf>,
        /// LiDAR config (JSON); defaults find the tag board.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Scans of one dwell with the tag at another position of the station, comma-separated;
        /// repeat for more positions. Where their board is found, what they show elsewhere is
        /// scenery: a look-alike standing still (a bag on a chair, a cone) is not taken.
        #[arg(long, value_name = "SCANS")]
        elsewhere: Vec<String>,
        /// Print every board the dwell shows (`{"boards": [...]}`, most board-like first), for
        /// several tags standing at once; exit 0 when at least one is found.
        #[arg(long)]
        boards: bool,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum SolveMethod {
    Kabsch,
    Robust,
    Weighted,
}

#[derive(Clone, Copy, ValueEnum, PartialEq)]
enum ExperimentKind {
    Clutter,
    Rotation,
    Window,
    Resolution,
    /// An uncalibrated radar with and without array self-calibration.
    Array,
    /// One tag at nine placements, three tags at three, a 30 s walk: accuracy and station time.
    Procedures,
    All,
}

#[derive(Clone, Copy, ValueEnum)]
enum TargetKind {
    Tag,
    Corner,
    None,
}

#[derive(Clone, Copy, ValueEnum)]
enum Dtype {
    Int16,
    Float32,
    Float64,
}

#[derive(Clone, Copy, ValueEnum)]
enum ScanFormat {
    Pcd,
    PcdAscii,
    PcdCompressed,
    Npy,
}

/// The scene, target and sensor pose shared by both simulators.
#[derive(clap::Args)]
struct SceneArgs {
    /// Preset scene: open (weak distant clutter), indoor (walls), cluttered (metal gates and
    /// columns 10–20 dB above a corner reflector).
    #[arg(long, default_value = "cluttered", value_parser = clap::builder::PossibleValuesParser::new(["open", "indoor", "cluttered"]).map(|s| s.parse::<SceneKind>().expect("listed")))]
    scene: SceneKind,
    /// The fiducial placed in the scene.
    #[arg(long, value_enum, default_value = "tag")]
    target: TargetKind,
    /// Target position X,Y in the scene frame (m).
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    at: Option<[f64; 2]>,
    /// Sensor pose X,Y,YAW_DEG in the scene frame.
    #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
    pose: Option<Pose2>,
    /// Seed of the simulator's noise and random phases.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A station as found: the scene's kerb or loading ramp (a hall's ceiling), a sign on a
    /// post, a backpack on a chair, a person and a traffic cone placed by --scene-seed clear of
    /// the sight lines, the target on a photo tripod. Give the radar and LiDAR the same
    /// --scene-seed to simulate one scene.
    #[arg(long)]
    station: bool,
    /// Seed of the --station distractors' placement.
    #[arg(long, default_value_t = 0)]
    scene_seed: u64,
    /// Height of the target's centre above the floor (m); 0.5 with --station, else 1.0.
    #[arg(long)]
    target_height: Option<f64>,
}

impl SceneArgs {
    /// The scene both simulators see; `radar` is where the target faces and the second sight
    /// line the distractors keep clear of (the LiDAR sits at the scene origin).
    fn build(&self, radar: [f64; 2]) -> Result<Scene> {
        let target = target_of(self.target, self.at)?;
        let scene = if self.station {
            Scene::station(
                self.scene,
                target,
                self.target_height.unwrap_or(0.5),
                &[[0.0, 0.0], radar],
                self.scene_seed,
            )
        } else {
            let s = Scene::preset(self.scene, target);
            match self.target_height {
                Some(h) => s.with_target_height(h),
                None => s,
            }
        };
        Ok(scene.facing(radar))
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum HeadKind {
    Vlp16,
    #[value(name = "os1-32")]
    Os1_32,
    #[value(name = "os1-64")]
    Os1_64,
    #[value(name = "os1-128")]
    Os1_128,
}

#[derive(Subcommand)]
enum SimulateSensor {
    /// Simulate one LiDAR scan of a preset scene or a station.
    Lidar(SimulateLidar),
    /// Simulate one radar frame of a preset scene.
    Radar(SimulateRadar),
}

#[derive(clap::Args)]
struct SimulateLidar {
    #[command(flatten)]
    scene: SceneArgs,
    /// The LiDAR head: beams and their elevations.
    #[arg(long, value_enum, default_value = "os1-64")]
    head: HeadKind,
    /// Height of the LiDAR above the floor (m); from 1.5 m it sits on a car's roof, whose
    /// body it sees and which hides the floor near the car.
    #[arg(long, default_value_t = 1.0)]
    height: f64,
    /// Where the target faces (the radar), X,Y.
    #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
    facing: Option<[f64; 2]>,
    /// File format of the scan.
    #[arg(long, value_enum, default_value = "pcd")]
    format: ScanFormat,
    /// Where to write the scan.
    #[arg(short = 'o', long)]
    output: PathBuf,
}

#[derive(clap::Args)]
struct SimulateRadar {
    #[command(flatten)]
    scene: SceneArgs,
    /// Radar config (JSON) to simulate; the paper's radar when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Per-sample SNR of the target's first harmonic (dB); default: 2 counts of noise.
    #[arg(long, allow_hyphen_values = true)]
    snr_db: Option<f64>,
    /// Sample type of the written cube.
    #[arg(long, value_enum, default_value = "int16")]
    dtype: Dtype,
    /// Tag oscillator offset (ppm).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    oscillator_ppm: f64,
    /// Where to write the cube (.npy).
    #[arg(short = 'o', long)]
    output: PathBuf,
    /// Also write the radar config the frame belongs to.
    #[arg(long)]
    config_out: Option<PathBuf>,
    /// Also write the ground truth (JSON).
    #[arg(long)]
    truth_out: Option<PathBuf>,
}

fn numbers(s: &str, n: usize) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|p| p.trim().parse::<f64>()).collect();
    match v {
        Ok(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
        _ => Err(format!(
            "expected {n} comma-separated finite numbers, got '{s}'"
        )),
    }
}

fn parse_xy(s: &str) -> Result<[f64; 2], String> {
    let v = numbers(s, 2)?;
    Ok([v[0], v[1]])
}

fn parse_pose(s: &str) -> Result<Pose2, String> {
    let v = numbers(s, 3)?;
    Ok(Pose2::new(v[0], v[1], v[2].to_radians()))
}

fn parse_window(s: &str) -> Result<CornerWindow, String> {
    let v = numbers(s, 4)?;
    Ok(CornerWindow {
        range_m: v[0],
        azimuth_rad: v[1].to_radians(),
        range_width_m: v[2],
        azimuth_width_rad: v[3].to_radians(),
    })
}

/// The LiDAR fiducial settings from a JSON file, or the defaults.
fn load_lidar_config(path: Option<&Path>) -> Result<LidarConfig> {
    let Some(p) = path else {
        return Ok(LidarConfig::default());
    };
    let text = std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
    LidarConfig::from_json(&text)
        .map_err(anyhow::Error::msg)
        .with_context(|| format!("in {}", p.display()))
}

fn load_config(path: Option<&Path>) -> Result<RadarConfig> {
    let Some(path) = path else {
        return Ok(RadarConfig::paper());
    };
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let config = RadarConfig::from_json(&text).with_context(|| format!("in {}", path.display()))?;
    for w in config.validate()? {
        eprintln!("warning: {w}");
    }
    Ok(config)
}

/// A radar cube from a `.npy` file, checked against its config.
fn load_cube(path: &Path, config: &RadarConfig) -> Result<Cube> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let array = npy::read(&bytes).with_context(|| format!("in {}", path.display()))?;
    Cube::from_npy(array, config).with_context(|| format!("in {}", path.display()))
}

fn detect_radar(
    frame: &Path,
    config: Option<&Path>,
    window: Option<CornerWindow>,
) -> Result<ExitCode> {
    let config = load_config(config)?;
    let cube = load_cube(frame, &config)?;
    let (json, found) = match window {
        None => {
            let det = TagDetector::new(&config)?;
            let outcomes = det.detect_all(&cube, &mut det.workspace())?;
            let found = outcomes.iter().all(|o| matches!(o, TagOutcome::Found(_)));
            let detections = outcomes
                .iter()
                .zip(&config.tags)
                .enumerate()
                .map(|(i, (o, t))| tag_entry(i, t.modulation_hz, o))
                .collect::<Result<Vec<_>>>()?;
            let doc = serde_json::json!({ "detections": detections });
            (serde_json::to_string_pretty(&doc)?, found)
        }
        Some(w) => {
            let out = CornerDetector::new(&config)?.detect(&cube, &w)?;
            let found = matches!(out, CornerOutcome::Found(_));
            (serde_json::to_string_pretty(&out)?, found)
        }
    };
    println!("{json}");
    Ok(if found {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_NOT_FOUND)
    })
}

/// One tag's entry in `detect radar`'s output: its index and its outcome, a not-found one with
/// the configured `modulation_hz` (a found one carries the measured value).
fn tag_entry(index: usize, modulation_hz: f64, outcome: &TagOutcome) -> Result<serde_json::Value> {
    let mut v = serde_json::to_value(outcome)?;
    let obj = v
        .as_object_mut()
        .context("a tag outcome serialises to an object")?;
    obj.insert("tag".into(), index.into());
    if matches!(outcome, TagOutcome::NotFound(_)) {
        obj.insert("modulation_hz".into(), modulation_hz.into());
    }
    Ok(v)
}

/// Places the target at random clear spots of each scene and prints how far each method lands
/// from the truth; the corner reflector gets a 60° × 2 m window centred on the truth.
fn demo(trials: u64, seed: u64, geometry: Geometry) -> Result<ExitCode> {
    use rand::{Rng, SeedableRng};
    let mut sim = RadarSim::paper();
    sim.pose = geometry.radar_pose(0.0);
    let tag = TagDetector::new(&sim.config)?;
    let corner = CornerDetector::new(&sim.config)?;
    let mut ws = tag.workspace();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    println!(
        "| scene | tag median error (cm) | tag max (cm) | corner median (cm) | corner > 30 cm |"
    );
    println!("|---|---|---|---|---|");
    for kind in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered] {
        let (mut te, mut ce) = (Vec::new(), Vec::new());
        for t in 0..trials {
            let empty = geometry.scene(kind, Target::None, &sim.pose, seed + t);
            let p = loop {
                let r: f64 = rng.random_range(1.5..14.0);
                let a: f64 = rng.random_range(-45f64..45.0).to_radians();
                let p = sim.pose.to_scene([r * a.cos(), r * a.sin()]);
                if empty.is_clear(p, 0.5) && empty.has_clear_view([sim.pose.x, sim.pose.y], p, 0.2)
                {
                    break p;
                }
            };
            let scene = |target| geometry.scene(kind, target, &sim.pose, seed + t);
            let f = sim.simulate(&scene(Target::tag(p[0], p[1])), seed + t);
            let truth = f.truth.xy_m.expect("target in view");
            te.push(match tag.detect(&f.cube(&sim.config), &mut ws)? {
                TagOutcome::Found(d) => (d.x_m - truth[0]).hypot(d.y_m - truth[1]),
                TagOutcome::NotFound(_) => f64::INFINITY,
            });
            let f = sim.simulate(&scene(Target::corner(p[0], p[1])), seed + t);
            let truth = f.truth.xy_m.expect("target in view");
            let w = CornerWindow {
                range_m: f.truth.range_m.expect("target in view"),
                azimuth_rad: f.truth.azimuth_rad.expect("target in view"),
                range_width_m: 2.0,
                azimuth_width_rad: 60f64.to_radians(),
            };
            ce.push(match corner.detect(&f.cube(&sim.config), &w)? {
                CornerOutcome::Found(d) => (d.x_m - truth[0]).hypot(d.y_m - truth[1]),
                CornerOutcome::NotFound(_) => f64::INFINITY,
            });
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        };
        let bad = ce.iter().filter(|e| **e > 0.3).count();
        println!(
            "| {kind:?} | {:.2} | {:.2} | {:.1} | {bad}/{trials} |",
            median(&mut te) * 100.0,
            te.iter().cloned().fold(0.0, f64::max) * 100.0,
            median(&mut ce) * 100.0,
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn target_of(kind: TargetKind, at: Option<[f64; 2]>) -> Result<Target> {
    Ok(match (kind, at) {
        (TargetKind::None, _) => Target::None,
        (_, None) => bail!("--at X,Y is required for a tag or corner target"),
        (TargetKind::Tag, Some([x, y])) => Target::tag(x, y),
        (TargetKind::Corner, Some([x, y])) => Target::corner(x, y),
    })
}

fn read_clouds<P: AsRef<Path>>(paths: &[P]) -> Result<Vec<PointCloud>> {
    paths
        .iter()
        .map(|p| {
            let p = p.as_ref();
            let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
            PointCloud::from_bytes(&bytes).with_context(|| format!("in {}", p.display()))
        })
        .collect()
}

fn detect_lidar(
    scans: &[PathBuf],
    config: Option<&Path>,
    elsewhere: &[String],
    boards: bool,
) -> Result<ExitCode> {
    let config = load_lidar_config(config)?;
    let mut scenery = caltag::lidar::Scenery::new();
    for dwell in elsewhere {
        let paths: Vec<&str> = dwell.split(',').filter(|p| !p.is_empty()).collect();
        let clouds = read_clouds(&paths)?;
        match caltag::lidar::detect(&PointCloud::merge(&clouds), &config) {
            LidarOutcome::Found(d) => {
                if !scenery.add_dwell(
                    clouds.iter().map(|c| c.points.iter().copied()),
                    [d.x_m, d.y_m],
                ) {
                    bail!(
                        "--elsewhere: the scenery passes {} cells",
                        caltag::lidar::scenery::MAX_CELLS
                    );
                }
            }
            LidarOutcome::NotFound(n) => {
                eprintln!("--elsewhere {dwell}: no board found ({n}); not used as scenery");
            }
        }
    }
    let clouds = read_clouds(scans)?;
    if boards {
        let found =
            caltag::lidar::detect_boards(&PointCloud::merge(&clouds), &config, Some(&scenery));
        let (json, code) = match found {
            Ok(b) if !b.is_empty() => (serde_json::json!({ "boards": b }), ExitCode::SUCCESS),
            Ok(_) => (
                serde_json::json!({"boards": [], "status": "not_found"}),
                ExitCode::from(EXIT_NOT_FOUND),
            ),
            Err(n) => (
                serde_json::json!({"boards": [], "status": "not_found", "reason": n.reason(), "detail": n.to_string()}),
                ExitCode::from(EXIT_NOT_FOUND),
            ),
        };
        println!("{}", serde_json::to_string_pretty(&json)?);
        return Ok(code);
    }
    let out =
        caltag::lidar::detect_with_scenery(&PointCloud::merge(&clouds), &config, Some(&scenery));
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(if matches!(out, LidarOutcome::Found(_)) {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_NOT_FOUND)
    })
}

/// One side of a pair as `caltag detect` printed it, or just x_m/y_m (radar: or range/azimuth).
/// `detect radar`'s `{"detections": [...]}` is taken when it holds one entry (one tag); with
/// several tags the pair names its tag's entry.
fn point_of(v: &serde_json::Value, what: &str) -> Result<[f64; 2]> {
    if let Some(list) = v.get("detections").and_then(|d| d.as_array()) {
        return match list.as_slice() {
            [one] => point_of(one, what),
            _ => bail!(
                "{what} holds {} detections (one per tag): give the entry of the tag this \
                 pair's board is",
                list.len()
            ),
        };
    }
    if v.get("status").and_then(|s| s.as_str()) == Some("not_found") {
        bail!("{what} is a not-found detection");
    }
    let num = |k: &str| v.get(k).and_then(|x| x.as_f64());
    match (num("x_m"), num("y_m"), num("range_m"), num("azimuth_rad")) {
        (Some(x), Some(y), _, _) => Ok([x, y]),
        (_, _, Some(r), Some(a)) => Ok([r * a.cos(), r * a.sin()]),
        _ => bail!("{what} needs x_m and y_m (or range_m and azimuth_rad)"),
    }
}

fn solve(
    pairs: &Path,
    options: Option<&Path>,
    method: Option<SolveMethod>,
    calibrate_array: bool,
    radar_config: Option<&Path>,
) -> Result<ExitCode> {
    let text =
        std::fs::read_to_string(pairs).with_context(|| format!("reading {}", pairs.display()))?;
    let json: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("in {}", pairs.display()))?;
    let list = json
        .as_array()
        .with_context(|| format!("{}: expected a JSON array of pairs", pairs.display()))?;
    let mut parsed = Vec::with_capacity(list.len());
    let mut responses = Vec::new();
    for (i, p) in list.iter().enumerate() {
        let radar = p
            .get("radar")
            .with_context(|| format!("pair {i}: missing \"radar\""))?;
        let lidar = p
            .get("lidar")
            .with_context(|| format!("pair {i}: missing \"lidar\""))?;
        parsed.push(Pair {
            radar: point_of(radar, &format!("pair {i} radar"))?,
            lidar: point_of(lidar, &format!("pair {i} lidar"))?,
        });
        if calibrate_array {
            let v = radar.get("array_response").with_context(|| {
                format!(
                    "pair {i} radar: no \"array_response\" (detect prints one for every tag found; \
                     --calibrate-array needs it)"
                )
            })?;
            let r: ArrayResponse = serde_json::from_value(v.clone())
                .with_context(|| format!("pair {i} radar: array_response"))?;
            r.check()
                .map_err(|e| anyhow::anyhow!("pair {i} radar: {e}"))?;
            responses.push(r);
        }
    }
    let mut opt = match options {
        Some(p) => serde_json::from_str::<SolveOptions>(
            &std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
        )
        .with_context(|| format!("in {}", p.display()))?,
        None => SolveOptions::default(),
    };
    if let Some(m) = method {
        opt.method = match m {
            SolveMethod::Kabsch => Method::Kabsch,
            SolveMethod::Robust => Method::Robust,
            SolveMethod::Weighted => Method::Weighted,
        };
    }
    opt.calibrate_array |= calibrate_array;
    opt.validate()
        .map_err(|e| anyhow::anyhow!("solver options: {e}"))?;
    let solution = if opt.calibrate_array {
        if responses.is_empty() {
            bail!(
                "the options ask for calibrate_array: pass --calibrate-array, so that the pairs' array responses are read"
            );
        }
        let factory = match radar_config {
            Some(p) => load_config(Some(p))?.rx_calibration,
            None => None,
        };
        let pairs: Vec<ArrayPair> = parsed
            .into_iter()
            .zip(responses)
            .map(|(pair, response)| ArrayPair { pair, response })
            .collect();
        let s = caltag::calib::solve_with_array(&pairs, factory.as_deref(), &opt)?;
        if let Some(a) = &s.array {
            for w in &a.warnings {
                eprintln!("warning: {w}");
            }
        }
        s
    } else {
        caltag::calib::solve(&parsed, &opt)?
    };
    println!("{}", serde_json::to_string_pretty(&solution)?);
    Ok(ExitCode::SUCCESS)
}

fn experiment(
    which: ExperimentKind,
    out: &Path,
    seed: u64,
    trials: usize,
    geometry: Geometry,
) -> Result<ExitCode> {
    if trials == 0 {
        bail!("--trials must be at least 1");
    }
    let settings = Settings {
        geometry,
        seed,
        trials,
        ..Settings::default()
    };
    let names: Vec<&str> = match which {
        ExperimentKind::Clutter => vec!["clutter"],
        ExperimentKind::Rotation => vec!["rotation"],
        ExperimentKind::Window => vec!["window"],
        ExperimentKind::Resolution => vec!["resolution"],
        ExperimentKind::Array => vec!["array"],
        ExperimentKind::Procedures => vec!["procedures"],
        ExperimentKind::All => vec![
            "clutter",
            "rotation",
            "window",
            "resolution",
            "array",
            "procedures",
        ],
    };
    let total: usize = names
        .iter()
        .map(|n| caltag::experiment::ticks(n, &settings))
        .sum();
    let bar = indicatif::ProgressBar::new(total as u64);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg:>10} [{bar:40}] {pos}/{len} runs, {elapsed_precise} (eta {eta})",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    let mut all = String::new();
    for name in names {
        bar.set_message(name);
        let md = caltag::report::run_and_write(name, &settings, out, &|| bar.inc(1))?;
        all.push_str(&md);
        all.push('\n');
    }
    bar.finish_and_clear();
    if which == ExperimentKind::All {
        std::fs::write(out.join("all.md"), &all)
            .with_context(|| format!("writing {}", out.join("all.md").display()))?;
    }
    println!("{all}");
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "service")]
#[derive(clap::Args)]
struct ServeFlags {
    /// HTTP address to listen on (default 127.0.0.1:8080); off loopback it needs station
    /// tokens or --insecure.
    #[arg(long)]
    listen: Option<String>,
    /// Data directory (default ./caltag-data).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Allow a non-loopback address without station tokens.
    #[arg(long)]
    insecure: bool,
    /// Begin an empty store where the data directory's database is missing or empty.
    #[arg(long)]
    init: bool,
    /// Serve HTTP only, without the Zenoh session.
    #[arg(long)]
    no_zenoh: bool,
    /// Zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    zenoh_listen: Vec<String>,
    /// Zenoh endpoint to connect to (repeatable), e.g. a depot router.
    #[arg(long)]
    zenoh_connect: Vec<String>,
}

#[cfg(feature = "service")]
fn serve(config: Option<&Path>, f: ServeFlags) -> Result<ExitCode> {
    let ServeFlags {
        listen,
        data,
        insecure,
        init,
        no_zenoh,
        zenoh_listen,
        zenoh_connect,
    } = f;
    let mut flags: Vec<(&str, toml::Value)> = Vec::new();
    let list =
        |v: Vec<String>| toml::Value::Array(v.into_iter().map(toml::Value::String).collect());
    if no_zenoh {
        flags.push(("zenoh.enabled", toml::Value::Boolean(false)));
    }
    if !zenoh_listen.is_empty() {
        flags.push(("zenoh.listen", list(zenoh_listen)));
    }
    if !zenoh_connect.is_empty() {
        flags.push(("zenoh.connect", list(zenoh_connect)));
    }
    if let Some(l) = listen {
        flags.push(("listen", toml::Value::String(l)));
    }
    if let Some(d) = data {
        flags.push(("data_dir", toml::Value::String(d.display().to_string())));
    }
    if insecure {
        flags.push(("insecure", toml::Value::Boolean(true)));
    }
    if init {
        flags.push(("init", toml::Value::Boolean(true)));
    }
    let config = caltag::config::ServiceConfig::load(config, std::env::vars(), &flags)?;
    use std::io::IsTerminal;
    let filter =
        tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into());
    // JSON lines for log collectors in containers; plain key=value text otherwise.
    if std::env::var("CALTAG_LOG_FORMAT").as_deref() == Ok("json") {
        tracing_subscriber::fmt()
            .json()
            .with_env_filter(filter)
            .init();
    } else {
        tracing_subscriber::fmt()
            .with_ansi(std::io::stdout().is_terminal())
            .with_env_filter(filter)
            .init();
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(config.listen)
            .await
            .with_context(|| format!("binding {}", config.listen))?;
        caltag::server::run(config, listener, shutdown_signal()).await?;
        Ok::<_, anyhow::Error>(())
    })?;
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "service")]
fn calibrate(
    recording: &Path,
    radar_config: &Path,
    lidar_config: Option<&Path>,
    radar_topic: Option<String>,
    lidar_topic: Option<String>,
    options: Option<&Path>,
) -> Result<ExitCode> {
    use caltag::session::recording::{Calibrate, calibrate};
    let radar = load_config(Some(radar_config))?;
    let lidar = load_lidar_config(lidar_config)?;
    let solve = match options {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            let v: serde_json::Value =
                serde_json::from_str(&text).with_context(|| format!("in {}", p.display()))?;
            caltag::session::solve::SolveOverrides::from_json(v)
                .map_err(anyhow::Error::msg)
                .with_context(|| format!("in {}", p.display()))?
        }
        None => Default::default(),
    };
    let c = Calibrate {
        radar,
        lidar,
        radar_topic,
        lidar_topic,
        solve,
        max_message_bytes: caltag::config::ServiceConfig::default().max_body_bytes,
    };
    let scratch = std::env::temp_dir().join(format!("caltag-calibrate-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).with_context(|| format!("creating {}", scratch.display()))?;
    let bar =
        progress_bar("calibrate [{bar:40}] {pos}/{len} messages, {elapsed_precise} (eta {eta})");
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let report = runtime.block_on(calibrate(recording, &c, &scratch, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    }));
    bar.finish_and_clear();
    let _ = std::fs::remove_dir_all(&scratch);
    let report = report?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

#[cfg(feature = "service")]
struct ReplayTo {
    http: Option<String>,
    session: Option<String>,
    token: Option<String>,
    zenoh: Option<String>,
    key: Option<String>,
}

#[cfg(feature = "service")]
fn replay(
    recording: &Path,
    to: ReplayTo,
    rate: &str,
    radar_topic: Option<&str>,
    lidar_topic: Option<&str>,
) -> Result<ExitCode> {
    use caltag::replay::{Pace, Target, replay};
    let pace = match rate {
        "max" => Pace(None),
        r => match r.parse::<f64>() {
            Ok(v) if v.is_finite() && v > 0.0 => Pace(Some(v)),
            _ => bail!("--rate must be a positive number or max, not {r}"),
        },
    };
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let bar =
        progress_bar("replay [{bar:40}] {pos}/{len} messages acknowledged, {elapsed_precise}");
    let report = runtime.block_on(async {
        let target = match (to.http, to.zenoh) {
            (Some(base), None) => Target::Http {
                base,
                session: to.session.context("--http needs --session")?,
                token: to.token,
            },
            (None, Some(endpoint)) => {
                let config = caltag::api::zenoh::zenoh_config(&caltag::config::ZenohConfig {
                    mode: "client".into(),
                    listen: vec![],
                    connect: vec![endpoint.clone()],
                    ..Default::default()
                })?;
                let session = zenoh::open(config)
                    .await
                    .map_err(|e| anyhow::anyhow!("zenoh {endpoint}: {e}"))?;
                Target::Zenoh {
                    session,
                    key: to.key.context("--zenoh needs --key")?,
                }
            }
            _ => bail!(
                "pass --http URL --session ID, or --zenoh ENDPOINT --key caltag/STATION/SESSION"
            ),
        };
        let r = replay(
            recording,
            &target,
            radar_topic,
            lidar_topic,
            pace,
            &|done, total| {
                bar.set_length(total as u64);
                bar.set_position(done as u64);
            },
        )
        .await?;
        if let Target::Zenoh { session, .. } = target {
            let _ = session.close().await;
        }
        Ok::<_, anyhow::Error>(r)
    });
    bar.finish_and_clear();
    println!("{}", serde_json::to_string_pretty(&report?)?);
    Ok(ExitCode::SUCCESS)
}

/// SIGINT or SIGTERM.
#[cfg(feature = "service")]
async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = term => {},
    }
}

/// Median wall time (ms) of each of `stages` over `n` rounds after one warm-up round; the
/// stages take turns within a round, so a slower spell of a shared machine hits them alike
/// and their ratios hold.
fn interleaved_medians<const N: usize>(n: usize, mut stages: [&mut dyn FnMut(); N]) -> [f64; N] {
    for f in stages.iter_mut() {
        f();
    }
    let mut times = [(); N].map(|_| Vec::with_capacity(n.max(1)));
    for _ in 0..n.max(1) {
        for (f, t) in stages.iter_mut().zip(times.iter_mut()) {
            let s = std::time::Instant::now();
            f();
            t.push(s.elapsed().as_secs_f64() * 1e3);
        }
    }
    times.map(|mut t| {
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    })
}

fn bench_radar(frame: Option<&Path>, config: Option<&Path>, iterations: usize) -> Result<ExitCode> {
    use std::hint::black_box;
    let config = load_config(config)?;
    let cube = match frame {
        Some(path) => load_cube(path, &config)?,
        None => {
            let mut sim = caltag::sim::RadarSim::paper();
            sim.config = config.clone();
            let f = sim.simulate(
                &caltag::sim::Scene::preset(
                    caltag::sim::SceneKind::Cluttered,
                    caltag::sim::Target::tag(7.0, -1.0),
                ),
                1,
            );
            caltag::sim::radar::cube_from_frame(&f)
        }
    };
    let det = TagDetector::new(&config)?;
    let mut ws = det.workspace();
    // The two stages share a workspace (the search reads the map stage 1 left), whole has its own.
    let stage_ws = std::cell::RefCell::new(det.workspace());
    // The floor: every sample read and transformed once (one FFT of each chirp of each
    // antenna at the pipeline's range FFT size).
    let mut floor_fft = caltag::radar::spectrum::FloorFft::new(&config);
    let [range_doppler, search, whole, floor] = interleaved_medians(
        iterations,
        [
            &mut || det.range_doppler(black_box(&cube), &mut stage_ws.borrow_mut()),
            &mut || {
                let _ = black_box(det.search_and_refine(&cube, &mut stage_ws.borrow_mut(), 0));
            },
            &mut || {
                let _ = black_box(det.detect(&cube, &mut ws));
            },
            &mut || {
                black_box(floor_fft.run(black_box(&cube)));
            },
        ],
    );
    let out = serde_json::json!({
        "frame": frame.map_or("simulated paper-size frame (cluttered, tag at 7 m)".to_string(), |p| p.display().to_string()),
        "shape": [cube.antennas, cube.chirps, cube.samples],
        "iterations": iterations,
        "threads": 1,
        "median_ms": {
            "range_fft_and_region_doppler": range_doppler,
            "search_and_music": search,
            "whole": whole,
            "floor_one_fft_per_chirp": floor,
        },
        "whole_over_floor": whole / floor,
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}

fn run() -> Result<ExitCode> {
    match Cli::parse().command {
        Command::Bench {
            what:
                BenchWhat::Radar {
                    frame,
                    config,
                    iterations,
                },
        } => bench_radar(frame.as_deref(), config.as_deref(), iterations),
        #[cfg(feature = "service")]
        Command::Serve { config, flags } => serve(config.as_deref(), flags),
        #[cfg(feature = "service")]
        Command::Calibrate {
            recording,
            radar_config,
            lidar_config,
            radar_topic,
            lidar_topic,
            options,
        } => calibrate(
            &recording,
            &radar_config,
            lidar_config.as_deref(),
            radar_topic,
            lidar_topic,
            options.as_deref(),
        ),
        #[cfg(feature = "service")]
        Command::Replay {
            recording,
            http,
            session,
            token,
            zenoh,
            key,
            rate,
            radar_topic,
            lidar_topic,
        } => replay(
            &recording,
            ReplayTo {
                http,
                session,
                token,
                zenoh,
                key,
            },
            &rate,
            radar_topic.as_deref(),
            lidar_topic.as_deref(),
        ),
        Command::Solve {
            pairs,
            options,
            method,
            calibrate_array,
            radar_config,
        } => solve(
            &pairs,
            options.as_deref(),
            method,
            calibrate_array,
            radar_config.as_deref(),
        ),
        Command::Experiment {
            which,
            out,
            seed,
            trials,
            geometry,
        } => experiment(which, &out, seed, trials, geometry.into()),
        Command::Detect {
            sensor:
                DetectSensor::Lidar {
                    scans,
                    config,
                    elsewhere,
                    boards,
                },
        } => detect_lidar(&scans, config.as_deref(), &elsewhere, boards),
        Command::Simulate {
            sensor: SimulateSensor::Lidar(args),
        } => simulate_lidar(args),
        Command::Demo {
            trials,
            seed,
            geometry,
        } => {
            if trials == 0 {
                bail!("--trials must be at least 1");
            }
            demo(trials, seed, geometry.into())
        }
        Command::Detect {
            sensor:
                DetectSensor::Radar {
                    frame,
                    config,
                    window,
                },
        } => detect_radar(&frame, config.as_deref(), window),
        Command::Simulate {
            sensor: SimulateSensor::Radar(args),
        } => simulate_radar(args),
    }
}

/// `caltag simulate lidar`: one scan of the scene from the LiDAR at its height and head.
fn simulate_lidar(args: SimulateLidar) -> Result<ExitCode> {
    let SimulateLidar {
        scene,
        head,
        height,
        facing,
        format,
        output,
    } = args;
    if !(height.is_finite() && height > 0.0 && height < 10.0) {
        bail!("--height must be between 0 and 10 m, got {height}");
    }
    let head = match head {
        HeadKind::Vlp16 => Head::vlp16(),
        HeadKind::Os1_32 => Head::os1(32),
        HeadKind::Os1_64 => Head::os1(64),
        HeadKind::Os1_128 => Head::os1(128),
    };
    let mut sim = if height >= 1.5 {
        LidarSim::roof(head, height)
    } else {
        LidarSim {
            head,
            height_m: height,
            ..LidarSim::default()
        }
    };
    if let Some(p) = scene.pose {
        sim.pose = p;
    }
    let seed = scene.seed;
    let scene = scene.build(facing.unwrap_or([0.0, 0.0]))?;
    let scan = sim.simulate(&scene, seed);
    let c = &scan.cloud;
    let bytes = match format {
        ScanFormat::Pcd => pcd::write(&c.points, c.intensity.as_deref(), pcd::Encoding::Binary),
        ScanFormat::PcdAscii => pcd::write(&c.points, c.intensity.as_deref(), pcd::Encoding::Ascii),
        ScanFormat::PcdCompressed => pcd::write(
            &c.points,
            c.intensity.as_deref(),
            pcd::Encoding::BinaryCompressed,
        ),
        ScanFormat::Npy => npy::write(&c.to_npy()),
    };
    std::fs::write(&output, bytes).with_context(|| format!("writing {}", output.display()))?;
    Ok(ExitCode::SUCCESS)
}

/// `caltag simulate radar`: one frame of the scene, with its config and ground truth if asked.
fn simulate_radar(args: SimulateRadar) -> Result<ExitCode> {
    let SimulateRadar {
        scene,
        config,
        snr_db,
        dtype,
        oscillator_ppm,
        output,
        config_out,
        truth_out,
    } = args;
    let mut sim = RadarSim::paper();
    sim.config = load_config(config.as_deref())?;
    if let Some(p) = scene.pose {
        sim.pose = p;
    }
    let seed = scene.seed;
    let scene = scene.build([sim.pose.x, sim.pose.y])?;
    if let Some(db) = snr_db {
        sim.noise = Noise::SnrDb(db);
    }
    sim.tag.oscillator_ppm = oscillator_ppm;
    sim.output = match dtype {
        Dtype::Int16 => OutputDtype::Int16,
        Dtype::Float32 => OutputDtype::Float32,
        Dtype::Float64 => OutputDtype::Float64,
    };
    let frame = sim.simulate(&scene, seed);
    std::fs::write(&output, npy::write(&frame.to_npy()))
        .with_context(|| format!("writing {}", output.display()))?;
    if let Some(p) = config_out {
        std::fs::write(&p, serde_json::to_string_pretty(&sim.config_out())?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = truth_out {
        std::fs::write(&p, serde_json::to_string_pretty(&frame.truth)?)
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if frame.truth.clipped > 0 {
        eprintln!(
            "warning: {} samples clipped at the int16 range",
            frame.truth.clipped
        );
    }
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", format!("{e:#}").replace('\n', " "));
            ExitCode::FAILURE
        }
    }
}

/// A progress bar on stderr for a recording's messages, its length set once they are counted.
fn progress_bar(template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(template)
            .expect("valid template")
            .progress_chars("=> "),
    );
    bar
}

#[cfg(test)]
mod tests {
    use super::Cli;
    use clap::CommandFactory;

    /// Every subcommand, positional and flag says what it is in `--help`.
    #[test]
    fn every_argument_has_help() {
        fn walk(c: &clap::Command, path: &str, missing: &mut Vec<String>) {
            let here = format!("{path} {}", c.get_name());
            if c.get_about().is_none() && !path.is_empty() {
                missing.push(format!("{here} (the subcommand)"));
            }
            for a in c.get_arguments() {
                let id = a.get_id().as_str();
                if id != "help" && id != "version" && a.get_help().is_none() {
                    missing.push(format!("{here} {id}"));
                }
            }
            for sub in c.get_subcommands() {
                if sub.get_name() != "help" {
                    walk(sub, &here, missing);
                }
            }
        }
        let mut missing = Vec::new();
        walk(&Cli::command(), "", &mut missing);
        assert!(missing.is_empty(), "no help for: {missing:#?}");
        Cli::command().debug_assert();
    }
}
