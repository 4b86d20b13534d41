//! Array self-calibration on simulated uncalibrated radars: receiver errors drawn per seed,
//! the tag carried over the field of view, the LiDAR side as the simulated OS1-64 and the
//! board detector give it.

use caltag::calib::array::{ArrayCalibration, ArrayModel, ArrayPair};
use caltag::calib::{Extrinsic, Method, Pair, SolveOptions, solve, solve_with_array};
use caltag::lidar::{LidarConfig, LidarOutcome, PointCloud};
use caltag::radar::config::RxCalibration;
use caltag::radar::{RadarConfig, TagDetector, TagOutcome};
use caltag::sim::lidar::LidarSim;
use caltag::sim::radar::cube_from_frame;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use rustfft::num_complex::Complex64;

/// The radar on the vehicle, in the LiDAR frame.
const POSE: Pose2 = Pose2 {
    x: 0.12,
    y: -0.05,
    yaw: 0.035,
};

fn truth() -> Extrinsic {
    Extrinsic {
        x_m: POSE.x,
        y_m: POSE.y,
        yaw_rad: POSE.yaw,
    }
}

/// A radar shipped without factory calibration: receivers off by `phase_deg` / `gain_db` rms
/// (hardware `seed`), the detector assuming ideal ones.
fn uncalibrated(seed: u64, phase_deg: f64, gain_db: f64) -> RadarSim {
    let mut sim = RadarSim::paper();
    sim.pose = POSE;
    sim.rx_phase_std_rad = phase_deg.to_radians();
    sim.rx_gain_std_db = gain_db;
    sim.hardware_seed = seed;
    sim
}

/// The tag at `n` places spread over ±`span_deg` of the radar's boresight at 3–10 m (ranges
/// interleaved so that angle and range do not go together), one frame and a 5-scan LiDAR
/// dwell each; the places the LiDAR detector does not accept are left out, as an operator
/// would place the tag again.
fn capture(
    sim: &RadarSim,
    config: &RadarConfig,
    n: usize,
    span_deg: f64,
    seed: u64,
) -> Vec<ArrayPair> {
    let det = TagDetector::new(config).unwrap();
    let lsim = LidarSim::default();
    let lcfg = LidarConfig::default();
    let mut pairs = Vec::new();
    for (k, (az, r)) in caltag::sim::scenes::fan(n, span_deg)
        .into_iter()
        .enumerate()
    {
        let p = POSE.to_scene([r * az.cos(), r * az.sin()]);
        let scene =
            Scene::preset(SceneKind::Open, Target::tag(p[0], p[1])).facing([POSE.x, POSE.y]);
        let s = seed * 1000 + k as u64;
        let frame = sim.simulate(&scene, s);
        let d = match det
            .detect(&cube_from_frame(&frame), &mut det.workspace())
            .unwrap()
        {
            TagOutcome::Found(d) => d,
            TagOutcome::NotFound(e) => panic!("seed {seed}, position {k}: radar: {e}"),
        };
        let scans: Vec<PointCloud> = (0..5)
            .map(|j| lsim.simulate(&scene, s * 7 + j).cloud)
            .collect();
        let LidarOutcome::Found(l) = caltag::lidar::detect(&PointCloud::merge(&scans), &lcfg)
        else {
            continue;
        };
        let l = [l.x_m, l.y_m];
        pairs.push(ArrayPair {
            pair: Pair {
                radar: [d.x_m, d.y_m],
                lidar: l,
            },
            response: *d
                .array_response
                .expect("a found tag carries its array response"),
        });
    }
    pairs
}

/// The simulated OS1-64's board centroid error per axis at 5 m, as measured over 12 seeds ×
/// 18 places (0.45 mrad tangential and 0.43 mm/m radial standard deviations): the column
/// spacing (6.1 mrad) dithered over 5 scans and the rings, and 2.5 cm range noise over the
/// board's points.
const LIDAR_SIGMA_AT_5M: f64 = 0.00225;

fn options() -> SolveOptions {
    let mut o = SolveOptions {
        method: Method::Kabsch,
        calibrate_array: true,
        ..SolveOptions::default()
    };
    o.noise.sigma_lidar_m = LIDAR_SIGMA_AT_5M;
    o.noise.sigma_range_m = 0.0002;
    o
}

struct Run {
    plain_yaw_err: f64,
    yaw_err: f64,
    translation_err: f64,
    cal: ArrayCalibration,
    truth_rx: Vec<Complex64>,
}

fn run(seed: u64, phase_deg: f64, gain_db: f64, n: usize, span_deg: f64) -> Run {
    let sim = uncalibrated(seed, phase_deg, gain_db);
    let pairs = capture(&sim, &sim.config, n, span_deg, seed);
    assert!(
        pairs.len() >= n - 2,
        "seed {seed}: the LiDAR kept {} of {n}",
        pairs.len()
    );
    let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
    let p = solve(&plain, &options()).unwrap();
    let s = solve_with_array(&pairs, None, &options()).unwrap();
    let t = truth();
    let g = sim.rx_gains();
    Run {
        plain_yaw_err: p.yaw_rad - t.yaw_rad,
        yaw_err: s.yaw_rad - t.yaw_rad,
        translation_err: (s.x_m - t.x_m).hypot(s.y_m - t.y_m),
        truth_rx: g.iter().map(|z| z / g[0]).collect(),
        cal: s.array.unwrap(),
    }
}

/// Each seed on its own thread, two at a time (the machine's cores).
fn runs(
    seeds: &[u64],
    phase_deg: impl Fn(u64) -> f64 + Sync,
    gain_db: impl Fn(u64) -> f64 + Sync,
    n: usize,
    span: f64,
) -> Vec<Run> {
    let mut out = Vec::new();
    for chunk in seeds.chunks(2) {
        std::thread::scope(|s| {
            let hs: Vec<_> = chunk
                .iter()
                .map(|&seed| {
                    let (ph, g) = (&phase_deg, &gain_db);
                    s.spawn(move || run(seed, ph(seed), g(seed), n, span))
                })
                .collect();
            out.extend(hs.into_iter().map(|h| h.join().unwrap()));
        });
    }
    out
}

/// The phases' part that is not linear across the array (least-squares line removed), deg.
fn nonlinear_deg(phases: &[f64]) -> Vec<f64> {
    let n = phases.len() as f64;
    let mm = (n - 1.0) / 2.0;
    let mp = phases.iter().sum::<f64>() / n;
    let sxx: f64 = (0..phases.len()).map(|m| (m as f64 - mm).powi(2)).sum();
    let b = phases
        .iter()
        .enumerate()
        .map(|(m, p)| (m as f64 - mm) * (p - mp))
        .sum::<f64>()
        / sxx;
    phases
        .iter()
        .enumerate()
        .map(|(m, p)| (p - mp - b * (m as f64 - mm)).to_degrees())
        .collect()
}

/// Wide geometry, 18 places over ±55°, receiver errors of 1–5° and 0.1–0.5 dB rms over 20
/// hardware seeds. Bounds:
/// - each self-calibrated yaw within 3σ of the truth, σ its own predicted standard
///   deviation (a Gaussian error passes 3σ with probability 0.997: 20 seeds all pass with 0.95);
/// - the root mean square of error/σ over the seeds within 30 % of 1: the sample value's own
///   standard error over 20 seeds is 1/√40 ≈ 16 %, so 30 % is 1.9 of them;
/// - the receivers' non-linear phases within 0.5° (σ_φ ≈ 0.1° at these SNRs and 18 places).
#[test]
fn wide_geometry_recovers_the_receivers_and_the_yaw_within_its_own_sigma() {
    let seeds: Vec<u64> = (1..=20).collect();
    let rs = runs(
        &seeds,
        |s| 1.0 + 4.0 * ((s * 7) % 20) as f64 / 19.0,
        |s| 0.1 + 0.4 * ((s * 3) % 20) as f64 / 19.0,
        18,
        55.0,
    );
    let mut z2 = 0.0;
    for (seed, r) in seeds.iter().zip(&rs) {
        let f = r
            .cal
            .full
            .as_ref()
            .expect("wide geometry determines the full fit");
        let z = r.yaw_err / f.sigma_yaw_rad;
        eprintln!(
            "seed {seed}: plain {:+.4}°, self-calibrated {:+.4}° (σ {:.4}°, z {z:+.2}), {:?}, {:.1} mm",
            r.plain_yaw_err.to_degrees(),
            r.yaw_err.to_degrees(),
            f.sigma_yaw_rad.to_degrees(),
            r.cal.chosen,
            r.translation_err * 1e3
        );
        assert!(z.abs() < 3.0, "seed {seed}: yaw {z:+.2}σ off");
        z2 += z * z;
        let est: Vec<f64> = f.receivers.iter().map(|c| c.phase_rad).collect();
        let tru: Vec<f64> = r.truth_rx.iter().map(|c| c.arg()).collect();
        for (m, (e, t)) in nonlinear_deg(&est)
            .iter()
            .zip(nonlinear_deg(&tru))
            .enumerate()
        {
            assert!(
                (e - t).abs() < 0.5,
                "seed {seed}: receiver {m} non-linear phase {e:.3}° vs {t:.3}°"
            );
        }
    }
    let rms_z = (z2 / rs.len() as f64).sqrt();
    eprintln!("rms of error/σ over {} seeds: {rms_z:.3}", rs.len());
    assert!(
        (0.7..1.3).contains(&rms_z),
        "predicted σ off the spread: rms z = {rms_z:.3}"
    );
}

/// The case, 3° / 0.3 dB rms, 18 places over ±55°: the plain solve's yaw is off by
/// the array's linear phase (≈ 0.1–0.3°), the self-calibrated one within 0.08° (3σ at the
/// σ ≈ 0.035° measured here) and the translation within 5 mm; the printed calibration, put in
/// the radar config, removes the azimuth bias from later detections: what is left is the
/// estimate's own linear-phase error, which moves sin θ as the yaw error moves θ, so at most
/// 3σ_yaw / cos 50° there (plus 0.01° of the detector's own noise), and less than half the
/// uncalibrated error.
#[test]
fn the_printed_calibration_removes_the_bias_of_later_detections() {
    let seeds = [3u64, 5, 7];
    let rs = runs(&seeds, |_| 3.0, |_| 0.3, 18, 55.0);
    for (&seed, r) in seeds.iter().zip(&rs) {
        assert_eq!(r.cal.chosen, ArrayModel::Full, "seed {seed}");
        assert!(
            r.yaw_err.abs() < 0.08f64.to_radians(),
            "seed {seed}: {:.4}°",
            r.yaw_err.to_degrees()
        );
        assert!(
            r.translation_err < 0.005,
            "seed {seed}: {:.1} mm",
            r.translation_err * 1e3
        );
        let sim = uncalibrated(seed, 3.0, 0.3);
        let mut pasted = sim.config.clone();
        pasted.rx_calibration = Some(r.cal.rx_calibration.clone());
        pasted.validate().unwrap();
        let (mut worst_before, mut worst_after) = (0.0f64, 0.0f64);
        for (k, az_deg) in [-50.0f64, -25.0, 0.0, 30.0, 50.0].iter().enumerate() {
            let az = az_deg.to_radians();
            let p = POSE.to_scene([6.0 * az.cos(), 6.0 * az.sin()]);
            let scene =
                Scene::preset(SceneKind::Open, Target::tag(p[0], p[1])).facing([POSE.x, POSE.y]);
            let frame = sim.simulate(&scene, 90_000 + seed * 10 + k as u64);
            let truth_az = frame.truth.azimuth_rad.unwrap();
            let cube = cube_from_frame(&frame);
            let err = |config: &RadarConfig| {
                let det = TagDetector::new(config).unwrap();
                match det.detect(&cube, &mut det.workspace()).unwrap() {
                    TagOutcome::Found(d) => (d.azimuth_rad - truth_az).abs(),
                    TagOutcome::NotFound(e) => panic!("{e}"),
                }
            };
            worst_before = worst_before.max(err(&sim.config));
            worst_after = worst_after.max(err(&pasted));
        }
        eprintln!(
            "seed {seed}: later detections' worst azimuth error {:.4}° uncalibrated, {:.4}° with the printed calibration",
            worst_before.to_degrees(),
            worst_after.to_degrees()
        );
        let sigma = r.cal.full.as_ref().unwrap().sigma_yaw_rad;
        let bound = 3.0 * sigma / 50f64.to_radians().cos() + 0.01f64.to_radians();
        assert!(
            worst_after < bound,
            "seed {seed}: {:.4}° (bound {:.4}°)",
            worst_after.to_degrees(),
            bound.to_degrees()
        );
        assert!(worst_after < worst_before / 2.0, "seed {seed}: no better");
    }
}

/// Narrow geometry, 9 places within ±20°: the full fit's σ (≈ 0.3°) is above the bias it
/// would remove (≈ 0.1–0.2°), so the non-linear fit is kept, the yaw left as the plain solve
/// has it (within its σ_N of it), and a warning tells the operator to widen the angles.
#[test]
fn narrow_geometry_warns_and_leaves_the_bias() {
    let seeds = [1u64, 2, 3, 4];
    let rs = runs(&seeds, |_| 3.0, |_| 0.3, 9, 20.0);
    for (&seed, r) in seeds.iter().zip(&rs) {
        assert_eq!(r.cal.chosen, ArrayModel::Nonlinear, "seed {seed}");
        let sigma_n = r.cal.nonlinear.sigma_yaw_rad;
        assert!(
            (r.yaw_err - r.plain_yaw_err).abs() < 3.0 * sigma_n,
            "seed {seed}: yaw moved {:.4}° (σ_N {:.4}°)",
            (r.yaw_err - r.plain_yaw_err).to_degrees(),
            sigma_n.to_degrees()
        );
        let w = r.cal.warnings.join(" ");
        assert!(
            w.contains("wider azimuths") && w.contains("-20°"),
            "seed {seed}: {w}"
        );
    }
}

/// An ideal array over wide angles: nothing to correct, the non-linear fit (the more precise)
/// kept, no warning, the calibration 1∠0 within its σ.
#[test]
fn an_ideal_array_is_left_alone() {
    let rs = runs(&[11], |_| 0.0, |_| 0.0, 18, 55.0);
    let r = &rs[0];
    assert_eq!(r.cal.chosen, ArrayModel::Nonlinear);
    assert!(r.cal.warnings.is_empty(), "{:?}", r.cal.warnings);
    for (c, s) in r
        .cal
        .rx_calibration
        .iter()
        .zip(&r.cal.rx_calibration_sigma)
        .skip(1)
    {
        assert!(
            (c.gain - 1.0).abs() < 4.0 * s.gain.max(1e-4),
            "{c:?} ± {s:?}"
        );
        assert!(
            c.phase_rad.abs() < 4.0 * s.phase_rad.max(1e-4),
            "{c:?} ± {s:?}"
        );
    }
    let _ = RxCalibration {
        gain: 1.0,
        phase_rad: 0.0,
    };
}

/// A radar never calibrated: receiver phases drawn with a 180° standard deviation (wrapped,
/// nearly uniform over the circle) and 2 dB of gain, through the default robust solve. The
/// uncorrected azimuths are off by tens of degrees, so the plain solve's RANSAC finds no
/// consensus or a partial one (6–11 of 18 places here, its yaw 8–31° off); the array solve
/// picks its positions by range, fits the full model from a start that needs no azimuth, and
/// recovers the yaw within 3σ and every receiver's phase within 4σ of the truth (4 seeds × 6
/// receivers all within 4σ: P ≈ 0.998).
#[test]
fn a_radar_never_calibrated_is_calibrated_through_the_robust_solve() {
    let seeds = [31u64, 32, 33, 34];
    let mut opt = options();
    opt.method = Method::Robust;
    for &seed in &seeds {
        let sim = uncalibrated(seed, 180.0, 2.0);
        let pairs = capture(&sim, &sim.config, 18, 55.0, seed);
        assert!(pairs.len() >= 16, "seed {seed}: LiDAR kept {}", pairs.len());
        let plain: Vec<Pair> = pairs.iter().map(|p| p.pair).collect();
        let plain = solve(&plain, &opt).map(|s| {
            format!(
                "{:+.2}° over {} inliers",
                (s.yaw_rad - truth().yaw_rad).to_degrees(),
                s.inliers.len()
            )
        });
        let s = solve_with_array(&pairs, None, &opt).unwrap();
        let cal = s.array.as_ref().unwrap();
        assert_eq!(
            cal.chosen,
            ArrayModel::Full,
            "seed {seed}: {:?}",
            cal.warnings
        );
        assert_eq!(s.inliers.len(), pairs.len(), "seed {seed}");
        let f = cal.chosen_fit();
        let z = (s.yaw_rad - truth().yaw_rad) / f.sigma_yaw_rad;
        eprintln!(
            "seed {seed}: plain {plain:?}, self-calibrated {:+.4}° (σ {:.4}°, z {z:+.2}), {:.1} mm",
            (s.yaw_rad - truth().yaw_rad).to_degrees(),
            f.sigma_yaw_rad.to_degrees(),
            (s.x_m - truth().x_m).hypot(s.y_m - truth().y_m) * 1e3
        );
        assert!(z.abs() < 3.0, "seed {seed}: yaw {z:+.2}σ off");
        // All 18 places over ±55° give σ ≈ 0.02–0.05° (the wide test); a fit over the plain
        // solve's partial consensus (6–11 places here) gives 0.2–2°.
        assert!(
            f.sigma_yaw_rad < 0.1f64.to_radians(),
            "seed {seed}: σ_yaw {:.3}°",
            f.sigma_yaw_rad.to_degrees()
        );
        let g = sim.rx_gains();
        for k in 1..g.len() {
            let truth = g[k] / g[0];
            let got = cal.correction()[k];
            let err = (got / truth).arg();
            let sigma = cal.rx_calibration_sigma[k].phase_rad;
            assert!(
                err.abs() < 4.0 * sigma,
                "seed {seed}, receiver {k}: {:.2}° off (σ {:.3}°)",
                err.to_degrees(),
                sigma.to_degrees()
            );
        }
    }
}
