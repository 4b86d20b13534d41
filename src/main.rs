//! The `caltag` command line.

use anyhow::{Context, Result, bail};
use caltag::formats::npy;
use caltag::radar::corner::{CornerDetector, CornerOutcome, CornerWindow};
use caltag::radar::{Cube, RadarConfig, TagDetector, TagOutcome};
use caltag::sim::{Noise, OutputDtype, Pose2, RadarSim, Scene, SceneKind, Target};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Exit status when the input was fine but no fiducial was found.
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
    /// Demo on simulated data: tag vs corner reflector in the open, indoor and cluttered scenes.
    Demo {
        #[arg(long, default_value_t = 20)]
        trials: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Write a simulated sensor frame.
    Simulate {
        #[command(subcommand)]
        sensor: SimulateSensor,
    },
}

#[derive(Subcommand)]
enum DetectSensor {
    /// Find the tag (or, with --window, a corner reflector) in a radar cube (.npy).
    Radar {
        frame: PathBuf,
        /// Radar config (JSON); the paper's radar when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Corner-reflector mode: RANGE_M,AZIMUTH_DEG,RANGE_WIDTH_M,AZIMUTH_WIDTH_DEG.
        #[arg(long, value_parser = parse_window)]
        window: Option<CornerWindow>,
    },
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

#[derive(Subcommand)]
enum SimulateSensor {
    /// Simulate one radar frame of a preset scene.
    Radar {
        #[arg(long, default_value = "cluttered")]
        scene: SceneKind,
        #[arg(long, value_enum, default_value = "tag")]
        target: TargetKind,
        /// Target position X,Y in the scene frame (m).
        #[arg(long, value_parser = parse_xy, allow_hyphen_values = true)]
        at: Option<[f64; 2]>,
        /// Radar pose X,Y,YAW_DEG in the scene frame.
        #[arg(long, value_parser = parse_pose, allow_hyphen_values = true)]
        pose: Option<Pose2>,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Radar config (JSON) to simulate; the paper's radar when absent.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Per-sample SNR of the target's first harmonic (dB); default: 2 counts of noise.
        #[arg(long, allow_hyphen_values = true)]
        snr_db: Option<f64>,
        #[arg(long, value_enum, default_value = "int16")]
        dtype: Dtype,
        /// Tag oscillator offset (ppm).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        oscillator_ppm: f64,
        #[arg(short = 'o', long)]
        output: PathBuf,
        /// Also write the radar config the frame belongs to.
        #[arg(long)]
        config_out: Option<PathBuf>,
        /// Also write the ground truth (JSON).
        #[arg(long)]
        truth_out: Option<PathBuf>,
    },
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

fn detect_radar(
    frame: &Path,
    config: Option<&Path>,
    window: Option<CornerWindow>,
) -> Result<ExitCode> {
    let config = load_config(config)?;
    let bytes = std::fs::read(frame).with_context(|| format!("reading {}", frame.display()))?;
    let array = npy::read(&bytes).with_context(|| format!("in {}", frame.display()))?;
    let cube = Cube::from_npy(array, &config).with_context(|| format!("in {}", frame.display()))?;
    let (json, found) = match window {
        None => {
            let det = TagDetector::new(&config)?;
            let out = det.detect(&cube, &mut det.workspace())?;
            let found = matches!(out, TagOutcome::Found(_));
            (serde_json::to_string_pretty(&out)?, found)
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

/// Places the target at random clear spots of each scene and prints how far each method lands
/// from the truth; the corner reflector gets a 60° × 2 m window centred on the truth.
fn demo(trials: u64, seed: u64) -> Result<ExitCode> {
    use rand::{Rng, SeedableRng};
    let sim = RadarSim::paper();
    let tag = TagDetector::new(&sim.config)?;
    let corner = CornerDetector::new(&sim.config)?;
    let mut ws = tag.workspace();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    println!(
        "| scene | tag median error (cm) | tag max (cm) | corner median (cm) | corner > 30 cm |"
    );
    println!("|---|---|---|---|---|");
    for kind in [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered] {
        let empty = Scene::preset(kind, Target::None);
        let (mut te, mut ce) = (Vec::new(), Vec::new());
        for t in 0..trials {
            let p = loop {
                let r: f64 = rng.random_range(1.5..14.0);
                let a: f64 = rng.random_range(-45f64..45.0).to_radians();
                let p = [r * a.cos(), r * a.sin()];
                if empty.is_clear(p, 0.5) {
                    break p;
                }
            };
            let f = sim.simulate(&Scene::preset(kind, Target::tag(p[0], p[1])), seed + t);
            let truth = f.truth.xy_m.expect("target in view");
            te.push(match tag.detect(&f.cube(&sim.config), &mut ws)? {
                TagOutcome::Found(d) => (d.x_m - truth[0]).hypot(d.y_m - truth[1]),
                TagOutcome::NotFound(_) => f64::INFINITY,
            });
            let f = sim.simulate(&Scene::preset(kind, Target::corner(p[0], p[1])), seed + t);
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

fn run() -> Result<ExitCode> {
    match Cli::parse().command {
        Command::Demo { trials, seed } => {
            if trials == 0 {
                bail!("--trials must be at least 1");
            }
            demo(trials, seed)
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
            sensor:
                SimulateSensor::Radar {
                    scene,
                    target,
                    at,
                    pose,
                    seed,
                    config,
                    snr_db,
                    dtype,
                    oscillator_ppm,
                    output,
                    config_out,
                    truth_out,
                },
        } => {
            let mut sim = RadarSim::paper();
            sim.config = load_config(config.as_deref())?;
            if let Some(p) = pose {
                sim.pose = p;
            }
            if let Some(db) = snr_db {
                sim.noise = Noise::SnrDb(db);
            }
            sim.tag.oscillator_ppm = oscillator_ppm;
            sim.output = match dtype {
                Dtype::Int16 => OutputDtype::Int16,
                Dtype::Float32 => OutputDtype::Float32,
                Dtype::Float64 => OutputDtype::Float64,
            };
            let target = match (target, at) {
                (TargetKind::None, _) => Target::None,
                (_, None) => bail!("--at X,Y is required for a tag or corner target"),
                (TargetKind::Tag, Some([x, y])) => Target::tag(x, y),
                (TargetKind::Corner, Some([x, y])) => Target::corner(x, y),
            };
            let frame = sim.simulate(&Scene::preset(scene, target), seed);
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
    }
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
