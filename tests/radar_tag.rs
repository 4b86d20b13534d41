//! Tag detection against simulator ground truth: noiseless accuracy, the Cramér–Rao bound,
//! clutter, signs and the oscillator offset.

use caltag::formats::npy::NpyData;
use caltag::radar::config::{DopplerSide, Sampling};
use caltag::radar::corner::{CornerDetector, CornerOutcome, CornerWindow};
use caltag::radar::cube::CubeError;
use caltag::radar::tag::Verdict;
use caltag::radar::{Detection, NotFound, RadarConfig, TagDetector, TagOutcome};
use caltag::sim::radar::cube_from_frame;
use caltag::sim::{Noise, OutputDtype, Pose2, RadarSim, Scene, SceneKind, Target, crb};
use rand::{Rng, SeedableRng};

fn detect(
    det: &TagDetector,
    sim: &RadarSim,
    scene: &Scene,
    seed: u64,
) -> (TagOutcome, caltag::sim::RadarTruth) {
    let frame = sim.simulate(scene, seed);
    let mut ws = det.workspace();
    (
        det.detect(&cube_from_frame(&frame), &mut ws).unwrap(),
        frame.truth,
    )
}

fn found(o: TagOutcome) -> Detection {
    match o {
        TagOutcome::Found(d) => d,
        TagOutcome::NotFound(n) => panic!("tag not found: {n}"),
    }
}

/// The tag at each of `ranges` (0.3 rad off boresight), its oscillator off by +`limit_ppm` and by
/// −`limit_ppm`, with `processing.max_oscillator_offset_ppm = limit_ppm`, seen by `sim`: each
/// outcome with its truth and a label naming the case.
fn detect_at_offsets(
    mut sim: RadarSim,
    limit_ppm: f64,
    ranges: impl Fn(&RadarConfig) -> Vec<f64>,
) -> Vec<(String, TagOutcome, caltag::sim::RadarTruth)> {
    let sampling = sim.config.sampling;
    sim.config.processing.max_oscillator_offset_ppm = limit_ppm;
    let det = TagDetector::new(&sim.config).unwrap();
    let mut out = Vec::new();
    for r in ranges(&sim.config) {
        for ppm in [limit_ppm, -limit_ppm] {
            sim.tag.oscillator_ppm = ppm;
            let scene = Scene::preset(
                SceneKind::Open,
                Target::tag(r * 0.3f64.cos(), r * 0.3f64.sin()),
            );
            let (o, t) = detect(&det, &sim, &scene, 3);
            let what = format!("{sampling:?}, limit {limit_ppm} ppm, at {ppm} ppm, {r} m");
            out.push((what, o, t));
        }
    }
    out
}

/// The range error (m) of a detection that must be found with both harmonics.
fn range_error_with_both_harmonics(what: &str, o: TagOutcome, t: &caltag::sim::RadarTruth) -> f64 {
    let d = match o {
        TagOutcome::Found(d) => d,
        TagOutcome::NotFound(n) => panic!("{what}: {n}"),
    };
    assert!(d.lower_hz.is_some(), "{what}: {:?}", d.quality.notes);
    let e = (d.range_m - t.range_m.unwrap()).abs();
    println!("{what}: range error {:.4} mm", e * 1e3);
    e
}

fn noiseless(sampling: Sampling) -> RadarSim {
    let mut sim = RadarSim::paper();
    sim.config.sampling = sampling;
    sim.noise = Noise::None;
    sim.output = OutputDtype::Float64;
    sim
}

#[test]
fn noiseless_frames_are_accurate_over_range_and_azimuth() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let sim = noiseless(sampling);
        let det = TagDetector::new(&sim.config).unwrap();
        let (mut worst_r, mut worst_a) = (0.0f64, 0.0f64);
        let (mut at_r, mut at_a) = ((0.0, 0.0), (0.0, 0.0));
        for r in [1.0, 2.0, 3.7, 6.0, 9.0, 12.5, 15.0] {
            for az_deg in [-60.0f64, -35.0, -10.0, 0.0, 20.0, 45.0, 60.0] {
                let az = az_deg.to_radians();
                let scene = Scene::preset(SceneKind::Open, Target::tag(r * az.cos(), r * az.sin()));
                let (o, t) = detect(&det, &sim, &scene, (r * 100.0) as u64 + az_deg as u64);
                let d = found(o);
                let (er, ea) = (
                    (d.range_m - t.range_m.unwrap()).abs(),
                    (d.azimuth_rad - t.azimuth_rad.unwrap()).abs(),
                );
                assert_eq!(d.quality.verdict, Verdict::Good, "{:?}", d.quality.notes);
                // `max_radial_speed_mps` is 0: the tag is taken to stand still, no speed is read.
                assert_eq!(d.radial_speed_mps, None, "at {r} m, {az_deg}°");
                if er > worst_r {
                    worst_r = er;
                    at_r = (r, az_deg);
                }
                if ea > worst_a {
                    worst_a = ea;
                    at_a = (r, az_deg);
                }
            }
        }
        println!(
            "{sampling:?}: worst noiseless range error {:.3} mm at {at_r:?}, azimuth {:.5}° at {at_a:?}",
            worst_r * 1e3,
            worst_a.to_degrees()
        );
        // No noise: only the estimator's own bias is left. Each receiver's extra delay gives it
        // its own beat frequency (±32 Hz across the array at ±60°); with real sampling that
        // costs up to 0.21 mm and 0.013° (at 1 m, 60°; below 0.07 mm and 0.006° elsewhere),
        // with complex sampling 0.012 mm and 0.0002°. Bounds 1.5× the worst: 0.3 mm (1/2000
        // of the resolution c/2B) and 0.02° (1/700 of the 8-element beamwidth).
        assert!(
            worst_r < 3e-4,
            "{sampling:?}: range error {worst_r} m at {at_r:?}"
        );
        assert!(
            worst_a < 0.02f64.to_radians(),
            "{sampling:?}: azimuth error {}° at {at_a:?}",
            worst_a.to_degrees()
        );
    }
}

/// A tag at its configured `max_range_m`, and at the `range_margin_m` beyond it that the region
/// also promises, whose oscillator is off by as much as `processing.max_oscillator_offset_ppm`
/// allows, either way, is found with both harmonics: the region holds every cell its
/// harmonics can reach, the lower harmonic's window too.
#[test]
fn a_tag_at_the_far_range_with_the_largest_allowed_offset_keeps_both_harmonics() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for limit_ppm in [2000.0, 10_000.0] {
            let far = |c: &RadarConfig| {
                let tag = c.tag();
                vec![tag.max_range_m, tag.max_range_m + 0.99 * tag.range_margin_m]
            };
            for (what, o, t) in detect_at_offsets(noiseless(sampling), limit_ppm, far) {
                let e = range_error_with_both_harmonics(&what, o, &t);
                // The noiseless bound (see noiseless_frames_are_accurate_over_range_and_azimuth):
                // the half-difference takes the offset out.
                assert!(e < 3e-4, "{what}: range error {e} m");
            }
        }
    }
}

/// Real sampling with a region that ends 300 Hz under Nyquist: 900.2 kHz (ν = +200 Hz, as the
/// paper's tag) and `max_range_m` chosen so that f_m + band is 1 MHz − 300 Hz. The upper
/// harmonic's bins reach past Nyquist by the oscillator's drift and the guard bins, which a
/// real spectrum does not have; the region keeps those below it. Tags 5 m and 10 m inside the
/// far range (19 and 36 kHz under Nyquist, where a real tone's mirror about f_s/2 lies over ten
/// range bins away), either oscillator offset, are found with both harmonics within the
/// noiseless bound.
#[test]
fn a_real_sampled_region_that_reaches_nyquist_keeps_the_bins_below_it() {
    let mut sim = noiseless(Sampling::Real);
    let c = &mut sim.config;
    c.tags[0].modulation_hz = 900.2e3;
    let per_m = c.beat_hz(1.0);
    let margin = c.tags[0].range_margin_m;
    c.tags[0].max_range_m = (c.sample_rate_hz / 2.0 - 300.0 - 900.2e3) / per_m - margin;
    c.validate().unwrap();
    let inside = |c: &RadarConfig| vec![c.tag().max_range_m - 5.0, c.tag().max_range_m - 10.0];
    for (what, o, t) in detect_at_offsets(sim, 2000.0, inside) {
        let what = format!("900.2 kHz to Nyquist, {what}");
        let e = range_error_with_both_harmonics(&what, o, &t);
        // The noiseless bound of the far-range test above.
        assert!(e < 3e-4, "{what}: range error {e} m");
    }
}

/// The angle search spans the whole half-plane in front of the array (±90°), not only the
/// ±60° of the other tests: tags at ±75° and ±85°, 5 m away, are found at their azimuth.
#[test]
fn a_tag_far_off_boresight_is_found_at_its_azimuth() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let sim = noiseless(sampling);
        let det = TagDetector::new(&sim.config).unwrap();
        for az_deg in [-85.0f64, -75.0, 75.0, 85.0] {
            let az = az_deg.to_radians();
            let scene = Scene::preset(SceneKind::Open, Target::tag(5.0 * az.cos(), 5.0 * az.sin()));
            let (o, t) = detect(&det, &sim, &scene, 7);
            let d = found(o);
            let ea = (d.azimuth_rad - t.azimuth_rad.unwrap()).abs();
            let er = (d.range_m - t.range_m.unwrap()).abs();
            println!(
                "{sampling:?} at {az_deg}°: azimuth error {:.5}°, range {:.4} mm",
                ea.to_degrees(),
                er * 1e3
            );
            // Noiseless, only the estimator's bias is left. Real sampling's, from each
            // receiver's own beat (its extra delay ∝ sin θ, read through a steering slope
            // ∝ cos θ), grows off boresight: 0.0135° at 75°, 0.049° at 85°; complex sampling's
            // is 0.0008° at most. Bounds 1.5× those.
            let bound_deg = match sampling {
                Sampling::Real if az_deg.abs() < 80.0 => 0.02,
                Sampling::Real => 0.075,
                Sampling::Complex => 0.0012,
            };
            assert!(
                ea.to_degrees() < bound_deg,
                "{sampling:?} at {az_deg}°: azimuth error {}°",
                ea.to_degrees()
            );
            // The range's noiseless bound (see noiseless_frames_are_accurate_over_range_and_azimuth).
            assert!(er < 3e-4, "{sampling:?} at {az_deg}°: range error {er} m");
        }
    }
}

/// A near tag whose oscillator is off by as much as `processing.max_oscillator_offset_ppm`
/// allows: its upper harmonic f_m′ + f_b lies below f_m when the oscillator runs slow, and under
/// real sampling its lower harmonic f_m′ − f_b lies above f_m when it runs fast, where the upper
/// is searched. At 1 m both harmonics are found and the range holds the noiseless bound; at
/// 0.5 m under real sampling the two are 2 f_b = 3.4 kHz apart, inside the Hann main lobe's
/// half-width (4 kHz for 992 samples at 2 MHz) once the offset moves the lower one nearer, and at
/// 0.4 m (2.7 kHz) the lower one shows no maximum of its own: the tag is found as accurately or
/// refused, never reported elsewhere (at 0.4 m only the main-lobe test refuses it, the default
/// `require_lower_harmonic` being off).
#[test]
fn a_near_tag_with_the_largest_allowed_offset_is_found_or_refused_never_misplaced() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for limit_ppm in [2000.0, 10_000.0] {
            for (what, o, t) in
                detect_at_offsets(noiseless(sampling), limit_ppm, |_| vec![1.0, 0.5, 0.4])
            {
                let d = match o {
                    TagOutcome::Found(d) => d,
                    TagOutcome::NotFound(NotFound::LowerHarmonicMissing { .. })
                        if sampling == Sampling::Real && t.range_m.unwrap() < 0.75 =>
                    {
                        println!("{what}: refused");
                        continue;
                    }
                    TagOutcome::NotFound(n) => panic!("{what}: {n}"),
                };
                assert!(d.lower_hz.is_some(), "{what}: {:?}", d.quality.notes);
                let e = (d.range_m - t.range_m.unwrap()).abs();
                let ea = (d.azimuth_rad - t.azimuth_rad.unwrap()).abs();
                println!(
                    "{what}: range error {:.4} mm, azimuth {:.5}°",
                    e * 1e3,
                    ea.to_degrees()
                );
                // The noiseless bounds (see noiseless_frames_are_accurate_over_range_and_azimuth).
                assert!(e < 3e-4, "{what}: range error {e} m");
                assert!(ea < 0.02f64.to_radians(), "{what}: azimuth error {ea} rad");
            }
        }
    }
}

/// The paper's f_m lies near f_s/4, so every odd harmonic of the tag folds back near the first:
/// harmonic −7 to 8(f_m′ − f_s/4) ± f_b from f_m, inside the decimated band of a near tag. Where
/// 8ν is near a multiple of the chirp rate (+2000 ppm: −7ν wraps to 12 Hz from ν) it shares the
/// first harmonic's Doppler as well, a third tone in the band of the two. Real sampling, 0.55 to
/// 0.9 m, ±2000 ppm: the range holds the noiseless bias of elsewhere, not the image's pull
/// (0.28–0.47 mm before the detector projected the tag's own images out of its range MUSIC).
#[test]
fn a_near_tag_s_own_folded_harmonic_on_its_doppler_does_not_pull_its_range() {
    let near = |_: &RadarConfig| (0..8).map(|k| 0.55 + 0.05 * k as f64).collect();
    let mut worst = 0.0f64;
    for (what, o, t) in detect_at_offsets(noiseless(Sampling::Real), 2000.0, near) {
        worst = worst.max(range_error_with_both_harmonics(&what, o, &t));
    }
    // The receivers' own beats leave up to 0.07 mm away from 60° (see
    // noiseless_frames_are_accurate_over_range_and_azimuth); 0.036 mm measured; 1.5× the first.
    assert!(worst < 1e-4, "range error {worst} m");
}

/// An oscillator off by up to the default tolerance either way moves the first harmonic's
/// Doppler by as many Hz (wrapped): from the paper's +200 Hz across zero below −400 ppm and
/// across the wrap (±962 Hz) above +1523 ppm. The default search follows it there: the
/// detection sits at the harmonic's own Doppler, not on a sidelobe, at the noiseless accuracy.
/// (From −520 to −280 ppm the harmonic is in the 60 Hz clutter notch, where nothing can be.)
#[test]
fn the_default_search_follows_an_offset_oscillator_across_zero_doppler_and_the_wrap() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let mut sim = noiseless(sampling);
        let c = sim.config.clone();
        let limit = c.processing.max_oscillator_offset_ppm;
        let det = TagDetector::new(&c).unwrap();
        let resolution = 1.0 / (c.chirps_per_frame as f64 * c.chirp_interval_s);
        let scene = Scene::preset(SceneKind::Open, Target::tag(7.0, 1.5));
        for ppm in [-limit, -1000.0, -700.0, 0.0, 1700.0, limit] {
            sim.tag.oscillator_ppm = ppm;
            let (o, t) = detect(&det, &sim, &scene, 21);
            let what = format!("{sampling:?} at {ppm} ppm");
            let d = match o {
                TagOutcome::Found(d) => d,
                TagOutcome::NotFound(n) => panic!("{what}: {n}"),
            };
            let truth_doppler = c.wrap_doppler_hz(t.modulation_hz.unwrap());
            let gap = c.doppler_gap_hz(d.doppler_hz, truth_doppler);
            let e = (d.range_m - t.range_m.unwrap()).abs();
            println!(
                "{what}: Doppler {:.1} Hz (truth {truth_doppler:.1}), range error {:.4} mm",
                d.doppler_hz,
                e * 1e3
            );
            // Off the harmonic's main lobe (half a resolution cell from its centre at most) the
            // peak would be a sidelobe of the window, 13 dB down at the least.
            assert!(
                gap <= 0.5 * resolution,
                "{what}: Doppler {} Hz",
                d.doppler_hz
            );
            assert!(d.lower_hz.is_some(), "{what}: {:?}", d.quality.notes);
            // The noiseless bound (see noiseless_frames_are_accurate_over_range_and_azimuth).
            assert!(e < 3e-4, "{what}: range error {e} m");
        }
    }
}

/// Complex sampling puts the lower harmonic at f_upper − 2 f_m. The paper's 500.2 kHz is near
/// f_s/4, where f_upper + 2 f_m wraps onto nearly the same bin; tags away from it must find
/// their lower harmonic too, at the noiseless accuracy in range and angle.
#[test]
fn complex_sampling_finds_the_lower_harmonic_of_tags_away_from_a_quarter_of_the_sample_rate() {
    for modulation_hz in [380.1e3, 620.3e3] {
        let mut sim = noiseless(Sampling::Complex);
        sim.config.tags[0].modulation_hz = modulation_hz;
        let det = TagDetector::new(&sim.config).unwrap();
        for (r, az) in [(3.0f64, -0.4f64), (9.5, 0.2)] {
            let scene = Scene::preset(SceneKind::Open, Target::tag(r * az.cos(), r * az.sin()));
            let (o, t) = detect(&det, &sim, &scene, 11);
            let d = found(o);
            let what = format!("{modulation_hz} Hz at {r} m");
            assert!(d.lower_hz.is_some(), "{what}: {:?}", d.quality.notes);
            let e = (d.range_m - t.range_m.unwrap()).abs();
            let ea = (d.azimuth_rad - t.azimuth_rad.unwrap()).abs();
            // The noiseless bounds (see noiseless_frames_are_accurate_over_range_and_azimuth).
            assert!(e < 3e-4, "{what}: range error {e} m");
            assert!(ea < 0.02f64.to_radians(), "{what}: azimuth error {ea} rad");
        }
    }
}

/// Complex sampling away from f_s/4 (380.1 kHz): each chirp group's lower harmonic is fitted in
/// its own band, mixed down by −f_m, and gives the angle MUSIC as many snapshots as the upper.
/// Over 200 seeded trials at −20 dB per sample the azimuth RMSE stays near the CRB of both
/// harmonics; a lower snapshot fitted at the wrong tone is noise, which would cost up to √2.
#[test]
fn complex_sampling_away_from_a_quarter_of_the_sample_rate_reaches_the_angle_bound() {
    let mut sim = RadarSim::paper();
    sim.config.sampling = Sampling::Complex;
    sim.config.tags[0].modulation_hz = 380.1e3;
    sim.noise = Noise::SnrDb(-20.0);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let scene = Scene::preset(SceneKind::Open, Target::tag(6.5, 2.5));
    let (mut se_a, mut bound) = (0.0, None);
    let trials = 200;
    for seed in 0..trials {
        let f = sim.simulate(&scene, 20_000 + seed);
        bound = crb::tag_bounds(&sim.config, &f.truth);
        let d = found(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
        assert!(d.lower_hz.is_some(), "seed {seed}: {:?}", d.quality.notes);
        se_a += (d.azimuth_rad - f.truth.azimuth_rad.unwrap()).powi(2);
    }
    let b = bound.unwrap().azimuth_rad;
    let ratio = (se_a / trials as f64).sqrt() / b;
    println!("azimuth RMSE {ratio:.3}× the CRB ({:.4}°)", b.to_degrees());
    // As in noisy_rmse_is_near_the_cramer_rao_bound: 200 trials estimate an RMSE to ±5 %.
    assert!(
        (0.8..=1.2).contains(&ratio),
        "azimuth RMSE {ratio}× the CRB"
    );
}

/// Radars whose chirp count is no multiple of the detector's staging (8 chirps per pass) and
/// whose array is not the paper's 8: 100 chirps and 6 receivers (4 for complex sampling), the
/// same accuracy as the paper's radar at the same places.
#[test]
fn other_chirp_counts_and_array_sizes_are_as_accurate() {
    for (sampling, rx) in [(Sampling::Real, 6), (Sampling::Complex, 4)] {
        let mut sim = noiseless(sampling);
        sim.config.chirps_per_frame = 100;
        sim.config.rx_antennas = rx;
        let det = TagDetector::new(&sim.config).unwrap();
        for (r, az_deg) in [(2.0, -35.0f64), (6.0, 0.0), (12.5, 45.0)] {
            let az = az_deg.to_radians();
            let scene = Scene::preset(SceneKind::Open, Target::tag(r * az.cos(), r * az.sin()));
            let (o, t) = detect(&det, &sim, &scene, 7);
            let d = found(o);
            let (er, ea) = (
                (d.range_m - t.range_m.unwrap()).abs(),
                (d.azimuth_rad - t.azimuth_rad.unwrap()).abs(),
            );
            // The noiseless bounds above: the estimator's own bias only.
            assert!(er < 3e-4, "{sampling:?} {rx} rx at {r} m {az_deg}°: {er} m");
            assert!(
                ea < 0.02f64.to_radians(),
                "{sampling:?} {rx} rx at {r} m {az_deg}°: {}°",
                ea.to_degrees()
            );
        }
    }
}

/// RMSE over 200 seeded trials stays near the CRB at per-sample SNRs above the breakdown (about
/// −34 dB here, where the 10 dB detection threshold stops being reached).
#[test]
fn noisy_rmse_is_near_the_cramer_rao_bound() {
    let mut sim = RadarSim::paper();
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let scene = Scene::preset(SceneKind::Open, Target::tag(6.5, 2.5));
    for snr_db in [-10.0, -20.0, -30.0] {
        sim.noise = Noise::SnrDb(snr_db);
        let (mut se_r, mut se_a) = (0.0, 0.0);
        let mut bound = None;
        let trials = 200;
        for seed in 0..trials {
            let f = sim.simulate(&scene, 10_000 + seed);
            bound = crb::tag_bounds(&sim.config, &f.truth);
            let d = found(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
            se_r += (d.range_m - f.truth.range_m.unwrap()).powi(2);
            se_a += (d.azimuth_rad - f.truth.azimuth_rad.unwrap()).powi(2);
        }
        let b = bound.unwrap();
        let rmse_r = (se_r / trials as f64).sqrt();
        let rmse_a = (se_a / trials as f64).sqrt();
        println!(
            "SNR {snr_db} dB: range RMSE {:.3} mm (CRB {:.3}, ×{:.2}); azimuth RMSE {:.4}° (CRB {:.4}, ×{:.2})",
            rmse_r * 1e3,
            b.range_m * 1e3,
            rmse_r / b.range_m,
            rmse_a.to_degrees(),
            b.azimuth_rad.to_degrees(),
            rmse_a / b.azimuth_rad
        );
        // 200 trials estimate an RMSE to ±5 % (1/√(2·200)), so 1.2× sits 4σ above an efficient
        // angle estimate; the range estimate loses up to 1.4× to the decimation filter's edge and
        // MUSIC's subarray (measured 1.1–1.4×), hence 1.6×. Below 0.8× the CRB itself is wrong.
        assert!(
            (0.8..=1.6).contains(&(rmse_r / b.range_m)),
            "range RMSE {rmse_r} vs CRB {}",
            b.range_m
        );
        assert!(
            (0.8..=1.2).contains(&(rmse_a / b.azimuth_rad)),
            "azimuth RMSE {rmse_a} vs CRB {}",
            b.azimuth_rad
        );
    }
}

/// Near breakdown (−33 dB per sample, 1 dB above it) a found tag peaks within 6 dB of the
/// detection threshold, 8 dB higher it does not: those within, and only those, are found
/// `degraded` with a note saying so.
#[test]
fn a_detection_near_the_threshold_is_degraded_and_says_why() {
    let mut sim = RadarSim::paper();
    let det = TagDetector::new(&sim.config).unwrap();
    let near = det.config().processing.detection_threshold_db + 6.0;
    let scene = Scene::preset(SceneKind::Open, Target::tag(6.5, 2.5));
    let (mut weak, mut strong) = (0, 0);
    for (snr_db, seed) in [-33.0, -25.0]
        .into_iter()
        .flat_map(|s| (0..20).map(move |k| (s, k)))
    {
        sim.noise = Noise::SnrDb(snr_db);
        let TagOutcome::Found(d) = detect(&det, &sim, &scene, seed).0 else {
            continue;
        };
        let noted = d.quality.notes.iter().any(|n| n.contains("within 6 dB"));
        assert_eq!(
            noted,
            d.snr_db < near,
            "SNR {} dB: {:?}",
            d.snr_db,
            d.quality
        );
        if noted {
            assert_eq!(d.quality.verdict, Verdict::Degraded);
            weak += 1;
        } else {
            strong += 1;
        }
    }
    println!("{weak} found within 6 dB of the threshold, {strong} above");
    assert!(
        weak > 0 && strong > 0,
        "{weak} near the threshold, {strong} above"
    );
}

#[test]
fn far_below_breakdown_the_detector_reports_not_found() {
    let mut sim = RadarSim::paper();
    sim.noise = Noise::SnrDb(-45.0);
    let det = TagDetector::new(&sim.config).unwrap();
    let scene = Scene::preset(SceneKind::Open, Target::tag(6.5, 2.5));
    for seed in 0..10 {
        let (o, _) = detect(&det, &sim, &scene, seed);
        assert!(
            matches!(
                o,
                TagOutcome::NotFound(NotFound::NothingAboveThreshold { .. })
            ),
            "{o:?}"
        );
    }
}

/// A placement `clearance` metres from every obstacle and in the radar's line of sight.
fn random_clear_point(kind: SceneKind, clearance: f64, rng: &mut impl Rng) -> [f64; 2] {
    let empty = Scene::preset(kind, Target::None);
    loop {
        let r: f64 = rng.random_range(1.5..14.0);
        let a: f64 = rng.random_range(-45f64..45.0).to_radians();
        let p = [r * a.cos(), r * a.sin()];
        if empty.is_clear(p, clearance) && empty.has_clear_view([0.0, 0.0], p, 0.1) {
            return p;
        }
    }
}

/// The zero-Doppler (static) level the detector reports the tag against. An ON-OFF tag's
/// reflection is half its amplitude at DC and 1/π in each first harmonic, so even alone its own
/// static echo is 10·log10(4/π²) = 3.9 dB above its harmonic: in the open scene the ratio is at
/// most −3.9 dB (measured −4.1 at 3 m, down to −14.5 where the ground adds); in the cluttered
/// hall the strongest static cell is a wall or a vehicle, far stronger (measured 16–38 dB lower
/// at the same places).
#[test]
fn peak_to_clutter_is_lower_in_clutter() {
    let sim = RadarSim::paper();
    let det = TagDetector::new(&sim.config).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(77);
    for t in 0..5 {
        let p = random_clear_point(SceneKind::Cluttered, 0.5, &mut rng);
        let p2c = |kind: SceneKind| {
            let (o, _) = detect(&det, &sim, &Scene::preset(kind, Target::tag(p[0], p[1])), t);
            found(o).peak_to_clutter_db
        };
        let (open, cluttered) = (p2c(SceneKind::Open), p2c(SceneKind::Cluttered));
        println!("{p:?}: peak to clutter {open:.1} dB open, {cluttered:.1} dB cluttered");
        // 0.5 dB over the tag's own DC line for the windows' scalloping; 25 dB below it for
        // the ground at 15 m.
        assert!(
            (-29.0..=-3.4).contains(&open),
            "{p:?}: {open} dB in the open"
        );
        assert!(
            cluttered < open - 10.0,
            "{p:?}: {cluttered} dB in clutter, {open} dB open"
        );
    }
}

/// A found harmonic's cell power follows the radar equation: received power falls as the
/// fourth power of range, 12.04 dB per doubling; the cell is a grid cell, so the Hann window's
/// scalloping (up to 1.42 dB) moves each value (measured drops 10.96 and 12.15 dB).
#[test]
fn harmonic_power_falls_as_range_to_the_fourth() {
    let sim = noiseless(Sampling::Real);
    let det = TagDetector::new(&sim.config).unwrap();
    let power = |r: f64| {
        let (o, _) = detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Open, Target::tag(r, 0.0)),
            1,
        );
        found(o).upper_cell.power_db
    };
    let (p2, p4, p8) = (power(2.0), power(4.0), power(8.0));
    println!("upper harmonic {p2:.2} dB at 2 m, {p4:.2} at 4 m, {p8:.2} at 8 m");
    for (near, far) in [(p2, p4), (p4, p8)] {
        let drop = near - far;
        assert!(
            (drop - 12.04).abs() < 1.5,
            "{drop} dB per doubling of range"
        );
    }
}

/// The paper's phenomenon: in clutter the tag is always found, the corner reflector with a
/// wide coarse-calibration window mostly is not.
#[test]
fn cluttered_scene_tag_always_found_corner_reflector_often_wrong() {
    let sim = RadarSim::paper();
    let det = TagDetector::new(&sim.config).unwrap();
    let corner = CornerDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2024);
    let trials = 200;
    let (mut worst_tag, mut corner_wrong) = (0.0f64, 0);
    for t in 0..trials {
        let p = random_clear_point(SceneKind::Cluttered, 0.5, &mut rng);
        let f = sim.simulate(
            &Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1])),
            t,
        );
        let d = found(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
        let truth = f.truth.xy_m.unwrap();
        let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
        // Clutter leaves the tag's band empty, so only noise and the clutter's far sidelobes
        // move it: worst of 200 placements measured 6.7 mm, bound 1.5× that.
        assert!(e < 0.01, "trial {t}: tag at {p:?} off by {e} m");
        worst_tag = worst_tag.max(e);

        let f = sim.simulate(
            &Scene::preset(SceneKind::Cluttered, Target::corner(p[0], p[1])),
            t,
        );
        let window = CornerWindow {
            range_m: f.truth.range_m.unwrap(),
            azimuth_rad: f.truth.azimuth_rad.unwrap(),
            range_width_m: 2.0,
            azimuth_width_rad: 60f64.to_radians(),
        };
        let truth = f.truth.xy_m.unwrap();
        match corner.detect(&cube_from_frame(&f), &window).unwrap() {
            CornerOutcome::Found(c) if (c.x_m - truth[0]).hypot(c.y_m - truth[1]) <= 0.3 => {}
            _ => corner_wrong += 1,
        }
    }
    let share = corner_wrong as f64 / trials as f64;
    println!(
        "cluttered, {trials} trials: tag worst error {:.2} mm; corner reflector (60° × 2 m window) wrong by > 0.3 m in {:.1} %",
        worst_tag * 1e3,
        share * 100.0
    );
    assert!(
        share > 0.5,
        "the corner reflector should mostly fail in heavy clutter, failed {share}"
    );
}

#[test]
fn corner_reflector_is_accurate_in_the_open() {
    let sim = RadarSim::paper();
    let corner = CornerDetector::new(&sim.config).unwrap();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(9);
    for t in 0..20 {
        // In the open means no other scatterer within a resolution cell (0.6 m).
        let p = random_clear_point(SceneKind::Open, 1.5, &mut rng);
        let f = sim.simulate(
            &Scene::preset(SceneKind::Open, Target::corner(p[0], p[1])),
            t,
        );
        let window = CornerWindow {
            range_m: f.truth.range_m.unwrap() + 0.03,
            azimuth_rad: f.truth.azimuth_rad.unwrap() - 0.02,
            range_width_m: 0.2,
            azimuth_width_rad: 10f64.to_radians(),
        };
        let truth = f.truth.xy_m.unwrap();
        match corner.detect(&cube_from_frame(&f), &window).unwrap() {
            CornerOutcome::Found(c) => {
                let e = (c.x_m - truth[0]).hypot(c.y_m - truth[1]);
                // The baseline's angle refinement stays on its coarse beam's peak at some
                // placements (0.10–0.15° seen, 16 and 32 mm at 9 and 13 m), so 4 cm; elsewhere
                // it is within 6 mm.
                assert!(e < 0.04, "trial {t}: corner reflector off by {e}");
            }
            CornerOutcome::NotFound(n) => panic!("{n}"),
        }
    }
}

#[test]
fn tag_on_the_left_has_positive_azimuth_and_documented_doppler() {
    let sim = noiseless(Sampling::Real);
    let det = TagDetector::new(&sim.config).unwrap();
    let d = found(
        detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Indoor, Target::tag(4.0, 2.0)),
            1,
        )
        .0,
    );
    assert!(d.azimuth_rad > 0.0 && d.y_m > 0.0);
    let d2 = found(
        detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Indoor, Target::tag(4.0, -2.0)),
            1,
        )
        .0,
    );
    assert!(d2.azimuth_rad < 0.0 && d2.y_m < 0.0);
    // Doppler = wrap(f_m T_r) / T_r: +200 Hz for 500.2 kHz at 520 µs.
    assert!((d.doppler_hz - 200.0).abs() < 2.0, "{}", d.doppler_hz);
    // 499.8 kHz puts the first harmonic at −200 Hz.
    let mut sim = sim.clone();
    sim.config.tags[0].modulation_hz = 499.8e3;
    let det = TagDetector::new(&sim.config).unwrap();
    let d = found(
        detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Open, Target::tag(4.0, 2.0)),
            1,
        )
        .0,
    );
    assert!((d.doppler_hz + 200.0).abs() < 2.0, "{}", d.doppler_hz);
}

#[test]
fn a_radar_turned_left_sees_the_tag_further_right() {
    let mut sim = noiseless(Sampling::Real);
    sim.pose = Pose2::new(0.0, 0.0, 20f64.to_radians());
    let det = TagDetector::new(&sim.config).unwrap();
    let d = found(
        detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Open, Target::tag(5.0, 0.0)),
            3,
        )
        .0,
    );
    assert!((d.azimuth_rad + 20f64.to_radians()).abs() < 0.05f64.to_radians());
}

#[test]
fn oscillator_offset_of_1000_ppm_barely_moves_the_half_difference_range() {
    for (ppm, side) in [
        (1000.0, DopplerSide::Expected),
        (-1000.0, DopplerSide::Both),
    ] {
        let mut sim = RadarSim::paper();
        sim.config.processing.doppler_side = side;
        let det = TagDetector::new(&sim.config).unwrap();
        let scene = Scene::preset(SceneKind::Indoor, Target::tag(8.0, -1.5));
        let base = found(detect(&det, &sim, &scene, 77).0);
        sim.tag.oscillator_ppm = ppm;
        let (o, truth) = detect(&det, &sim, &scene, 77);
        let off = found(o);
        let moved = (off.range_m - base.range_m).abs();
        assert!(moved < 5e-3, "{ppm} ppm moved the range by {moved}");
        let fm = truth.modulation_hz.unwrap();
        assert!(
            (off.modulation_hz - fm).abs() < 20.0,
            "measured {} vs {fm}",
            off.modulation_hz
        );
        // The fallback (upper − nominal f_m) would be off by f_m·10⁻³ × 0.3 mm/Hz ≈ 0.15 m.
        let naive = (off.upper_hz - sim.config.tag().modulation_hz) * sim.config.metres_per_hz();
        assert!((naive - truth.range_m.unwrap()).abs() > 0.1);
    }
}

#[test]
fn calibrated_receiver_errors_are_divided_out() {
    let mut sim = noiseless(Sampling::Real);
    sim.rx_gain_std_db = 1.0;
    sim.rx_phase_std_rad = 0.3;
    let scene = Scene::preset(SceneKind::Open, Target::tag(6.0, 3.0));
    let uncal = TagDetector::new(&sim.config).unwrap();
    let mut worst_uncalibrated = 0.0f64;
    for hardware_seed in 0..5 {
        sim.hardware_seed = hardware_seed;
        let det = TagDetector::new(&sim.config_out()).unwrap();
        let (o, t) = detect(&det, &sim, &scene, 5);
        let err = (found(o).azimuth_rad - t.azimuth_rad.unwrap()).abs();
        assert!(
            err < 0.05f64.to_radians(),
            "hardware {hardware_seed}: {}°",
            err.to_degrees()
        );
        // Without the factory calibration the same frames give biased azimuths.
        let d = found(detect(&uncal, &sim, &scene, 5).0);
        worst_uncalibrated = worst_uncalibrated.max((d.azimuth_rad - t.azimuth_rad.unwrap()).abs());
    }
    assert!(
        worst_uncalibrated > 0.5f64.to_radians(),
        "{}°",
        worst_uncalibrated.to_degrees()
    );
}

#[test]
fn no_tag_in_clutter_is_not_found() {
    for (sampling, speed) in [
        (Sampling::Real, 0.0),
        (Sampling::Real, 1.5),
        (Sampling::Complex, 0.0),
        (Sampling::Complex, 1.5),
    ] {
        // With motion allowed a region holding nothing above threshold is searched for a
        // lower harmonic alone, which must clear the same threshold over the same median.
        let mut sim = RadarSim::paper();
        sim.config.sampling = sampling;
        sim.config.processing.max_radial_speed_mps = speed;
        let det = TagDetector::new(&sim.config).unwrap();
        for kind in [SceneKind::Open, SceneKind::Cluttered] {
            for seed in 0..5 {
                let (o, _) = detect(&det, &sim, &Scene::preset(kind, Target::None), seed);
                assert!(
                    matches!(
                        o,
                        TagOutcome::NotFound(NotFound::NothingAboveThreshold { .. })
                    ),
                    "{sampling:?}, {speed} m/s, {kind:?}: {o:?}"
                );
            }
        }
    }
}

/// A tag past the far end of its region is refused on that edge, still or walked: with motion
/// allowed only the notch's edge waits for the search from the lower harmonic.
#[test]
fn a_tag_beyond_the_region_is_reported_on_the_edge() {
    for max_speed in [0.0, 1.5] {
        let mut sim = RadarSim::paper();
        sim.config.processing.max_radial_speed_mps = max_speed;
        let det = TagDetector::new(&sim.config).unwrap();
        let limit = sim.config.tag().max_range_m + sim.config.tag().range_margin_m;
        let (o, _) = detect(
            &det,
            &sim,
            &Scene::preset(SceneKind::Open, Target::tag(limit + 0.6, 0.0)),
            1,
        );
        match o {
            TagOutcome::NotFound(NotFound::PeakOnRegionEdge { edge, .. }) => {
                assert_eq!(edge, "far-range", "max {max_speed} m/s")
            }
            o => panic!("max {max_speed} m/s: {o:?}"),
        }
    }
}

/// A tag whose oscillator is further off than `max_oscillator_offset_ppm` allows leaves its
/// Doppler lane: the edge reported is the side it left by (towards zero Doppler or away), for a
/// tag of positive and of negative Doppler alike, so the user knows which setting to widen.
#[test]
fn a_tag_beyond_its_doppler_lane_names_the_side_it_left_by() {
    // 500.2 kHz folds to +200 Hz on the paper's 520 µs chirps; 501.73 kHz to −193 Hz.
    for modulation_hz in [500.2e3, 501.73e3] {
        let mut sim = RadarSim::paper();
        sim.config.tags[0].modulation_hz = modulation_hz;
        sim.config.processing.max_oscillator_offset_ppm = 100.0;
        let det = TagDetector::new(&sim.config).unwrap();
        let (centre, half) = sim.config.tag_lane_hz(sim.config.tag());
        for (away, edge) in [(1.0, "Doppler-lane"), (-1.0, "minimum-Doppler")] {
            // An offset δ moves the harmonic's Doppler by δ. 3 Hz (1.6 fine bins) past the
            // lane's edge, the edge cell is on the peak's main lobe (±2 bins, 30 Hz).
            let shift_hz = away * centre.signum() * (half + 3.0);
            sim.tag.oscillator_ppm = shift_hz / modulation_hz * 1e6;
            let scene = Scene::preset(SceneKind::Open, Target::tag(6.0, 0.5));
            match detect(&det, &sim, &scene, 5).0 {
                TagOutcome::NotFound(NotFound::PeakOnRegionEdge { edge: e, .. }) => {
                    assert_eq!(e, edge, "{modulation_hz} Hz moved {shift_hz:+.1} Hz")
                }
                o => panic!("{modulation_hz} Hz moved {shift_hz:+.1} Hz: {o:?}"),
            }
        }
        // With motion allowed the lane widens by the largest f_D and keeps to ν's side of zero;
        // past its outer edge the tag is refused there too (only the notch's edge waits for the
        // search from the lower harmonic, which would find this one outside the lane).
        sim.config.processing.max_radial_speed_mps = 1.5;
        let det = TagDetector::new(&sim.config).unwrap();
        let (centre, half) = sim.config.tag_lane_hz(sim.config.tag());
        let shift_hz = centre.signum() * (half + 3.0);
        sim.tag.oscillator_ppm = shift_hz / modulation_hz * 1e6;
        let scene = Scene::preset(SceneKind::Open, Target::tag(6.0, 0.5));
        match detect(&det, &sim, &scene, 5).0 {
            TagOutcome::NotFound(NotFound::PeakOnRegionEdge { edge, .. }) => {
                assert_eq!(
                    edge, "Doppler-lane",
                    "walked, {modulation_hz} Hz moved {shift_hz:+.1} Hz"
                )
            }
            o => panic!("walked, {modulation_hz} Hz moved {shift_hz:+.1} Hz: {o:?}"),
        }
    }
}

/// An oscillator off by ±2/T_r (±3846 Hz, ±7689 ppm against a 100 ppm limit) keeps the
/// harmonic's Doppler at ν, so the upper is found, but the harmonics' beats move by δ and the
/// lower lies 2δ = 3.9 range bins from where the upper puts it, past the search's tolerance
/// (2 bins + twice the drift). The searched bin nearest it is no maximum of its own, its
/// neighbour outside being stronger: no lower harmonic is taken, and the detection falls back to
/// upper − f_m, `degraded` with the note that says so (1.15 m off: δ × 0.30 mm/Hz). Taking the
/// edge bin instead reported `good` a lower harmonic the config rules out (here the refinement's
/// window, 1.5 bins either side, reached the true one: 21 mm off). Either sign, so that each
/// side's neighbour is checked under both samplings (complex sampling's mirror puts the lower
/// at −2δ).
#[test]
fn a_lower_harmonic_past_the_drift_tolerance_is_not_taken_at_the_tolerance_s_edge() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for sign in [1.0, -1.0] {
            let mut sim = noiseless(sampling);
            sim.config.processing.max_oscillator_offset_ppm = 100.0;
            let det = TagDetector::new(&sim.config).unwrap();
            let f_m = sim.config.tag().modulation_hz;
            let delta = sign * 2.0 / sim.config.chirp_interval_s;
            sim.tag.oscillator_ppm = delta / f_m * 1e6;
            let scene = Scene::preset(SceneKind::Open, Target::tag(6.0, 0.5));
            let what = format!("{sampling:?}, δ {delta:+.1} Hz");
            let d = found(detect(&det, &sim, &scene, 9).0);
            assert_eq!(d.lower_hz, None, "{what}: {d:?}");
            assert_eq!(d.quality.verdict, Verdict::Degraded, "{what}");
            assert!(
                d.quality
                    .notes
                    .iter()
                    .any(|n| n.contains("lower harmonic not found")),
                "{what}: {:?}",
                d.quality.notes
            );
        }
    }
}

#[test]
fn mis_shaped_and_mis_typed_cubes_are_typed_errors() {
    let sim = RadarSim::paper();
    let frame = sim.simulate(&Scene::preset(SceneKind::Open, Target::tag(5.0, 0.0)), 1);
    let cube = cube_from_frame(&frame);
    let mut other = RadarConfig::paper();
    other.chirps_per_frame = 64;
    let det = TagDetector::new(&other).unwrap();
    let e = det.detect(&cube, &mut det.workspace()).unwrap_err();
    assert!(
        matches!(&e, CubeError::Shape { got, expected } if *got == vec![8, 128, 992] && *expected == [8, 64, 992]),
        "{e:?}"
    );
    let mut complex = RadarConfig::paper();
    complex.sampling = Sampling::Complex;
    let det = TagDetector::new(&complex).unwrap();
    let e = det.detect(&cube, &mut det.workspace()).unwrap_err();
    assert!(
        matches!(&e, CubeError::Dtype { sampling, .. } if sampling == "complex"),
        "{e:?}"
    );
}

/// The three tags: regions 325–434, 445–554 and 565–674 kHz on the paper's radar.
const THREE_TAGS_HZ: [f64; 3] = [500.2e3, 620.3e3, 380.1e3];

fn with_tags(base: &RadarConfig, modulations: &[f64]) -> RadarConfig {
    let mut c = base.clone();
    c.tags = modulations
        .iter()
        .map(|&f| caltag::radar::config::TagConfig {
            modulation_hz: f,
            ..base.tag().clone()
        })
        .collect();
    c
}

/// Three tags, each with its own crystal error, in the cluttered hall: one pass finds each where
/// a single-tag detector run on the same frame for that tag alone finds it (the shared range FFT
/// and the union of regions change no cell), and within the bound of the single-tag clutter test.
#[test]
fn three_tags_in_a_cluttered_frame_are_each_found_in_one_pass() {
    use caltag::sim::SceneTag;
    let mut sim = RadarSim::paper();
    let base = sim.config.clone();
    sim.config = with_tags(&base, &THREE_TAGS_HZ);
    let det = TagDetector::new(&sim.config).unwrap();
    let singles: Vec<TagDetector> = THREE_TAGS_HZ
        .iter()
        .map(|&f| TagDetector::new(&with_tags(&base, &[f])).unwrap())
        .collect();
    let mut ws = det.workspace();
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1903);
    let mut worst = [0.0f64; 3];
    for t in 0..20 {
        let mut places: Vec<[f64; 2]> = Vec::new();
        while places.len() < 3 {
            let p = random_clear_point(SceneKind::Cluttered, 0.5, &mut rng);
            if places
                .iter()
                .all(|q| (q[0] - p[0]).hypot(q[1] - p[1]) > 1.0)
            {
                places.push(p);
            }
        }
        // A crystal's ±100 ppm, drawn per tag.
        let ppm: Vec<f64> = (0..3).map(|_| rng.random_range(-100.0..100.0)).collect();
        sim.tag.oscillator_ppm = ppm[0];
        let more = (1..3)
            .map(|i| SceneTag {
                oscillator_ppm: ppm[i],
                ..SceneTag::new(places[i][0], places[i][1], THREE_TAGS_HZ[i])
            })
            .collect();
        let scene = Scene::preset(
            SceneKind::Cluttered,
            Target::tag(places[0][0], places[0][1]),
        )
        .with_more_tags(more);
        let frame = sim.simulate(&scene, t);
        let cube = cube_from_frame(&frame);
        let all = det.detect_all(&cube, &mut ws).unwrap();
        assert_eq!(all.len(), 3);
        let truths = [
            frame.truth.xy_m.unwrap(),
            frame.truth.more_tags[0].unwrap().xy_m,
            frame.truth.more_tags[1].unwrap().xy_m,
        ];
        for (i, o) in all.into_iter().enumerate() {
            let d = found(o);
            let e = (d.x_m - truths[i][0]).hypot(d.y_m - truths[i][1]);
            worst[i] = worst[i].max(e);
            // Same bound as one tag in the same hall (worst of 200 placements 6.7 mm).
            assert!(
                e < 0.01,
                "trial {t}, tag {i} at {:?}: off by {e} m",
                places[i]
            );
            let alone = found(
                singles[i]
                    .detect(&cube, &mut singles[i].workspace())
                    .unwrap(),
            );
            assert!(
                (alone.range_m - d.range_m).abs() < 1e-9
                    && (alone.azimuth_rad - d.azimuth_rad).abs() < 1e-12,
                "trial {t}, tag {i}: one pass {} m {} rad, alone {} m {} rad",
                d.range_m,
                d.azimuth_rad,
                alone.range_m,
                alone.azimuth_rad
            );
            let f_true = THREE_TAGS_HZ[i] * (1.0 + ppm[i] * 1e-6);
            assert!(
                (d.modulation_hz - f_true).abs() < 5.0,
                "tag {i}: f_m {} Hz measured, {f_true} Hz true",
                d.modulation_hz
            );
        }
    }
    println!(
        "three tags, 20 cluttered frames: worst errors {:.2}, {:.2}, {:.2} mm",
        worst[0] * 1e3,
        worst[1] * 1e3,
        worst[2] * 1e3
    );
}

/// A tag missing from the frame is a not-found of its own; the others are still found. The
/// strongest cell of the missing 620.3 kHz tag's region is the 380.1 kHz tag's 7th harmonic
/// (from 9 m, folded to 629.7 kHz): the reason names it.
#[test]
fn a_missing_tag_is_not_found_and_the_others_are() {
    use caltag::sim::SceneTag;
    let mut sim = RadarSim::paper();
    sim.config = with_tags(&sim.config, &THREE_TAGS_HZ);
    let det = TagDetector::new(&sim.config).unwrap();
    let scene = Scene::preset(SceneKind::Indoor, Target::tag(5.0, 1.0))
        .with_more_tags(vec![SceneTag::new(9.0, -2.0, THREE_TAGS_HZ[2])]);
    let frame = sim.simulate(&scene, 4);
    let all = det
        .detect_all(&cube_from_frame(&frame), &mut det.workspace())
        .unwrap();
    assert!(matches!(all[0], TagOutcome::Found(_)), "{:?}", all[0]);
    assert!(
        matches!(
            all[1],
            TagOutcome::NotFound(NotFound::HiddenByHarmonic {
                harmonic: -7,
                of_modulation_hz: 380.1e3,
                ..
            })
        ),
        "{:?}",
        all[1]
    );
    let d = found(all[2].clone());
    let truth = frame.truth.more_tags[0].unwrap().xy_m;
    assert!((d.x_m - truth[0]).hypot(d.y_m - truth[1]) < 0.01, "{d:?}");
}

/// Two tags whose range regions overlap are told apart by their Doppler lanes once the
/// oscillator tolerance is narrow enough (100 ppm: lanes 200 ± 80 Hz and −669 ± 83 Hz), and
/// refused while it spans the whole Doppler axis (the default 2000 ppm, or any tolerance with
/// `doppler_side: both`).
#[test]
fn overlapping_regions_are_separated_by_narrow_doppler_lanes() {
    use caltag::sim::SceneTag;
    let mut sim = RadarSim::paper();
    sim.config = with_tags(&sim.config, &[500.2e3, 530.1e3]);
    let refused = |c: &RadarConfig| {
        let e = TagDetector::new(c).err().expect("refused");
        assert_eq!(e.field, "tags[1].modulation_hz", "{e}");
        assert!(e.message.contains("tags[0]"), "{e}");
    };
    refused(&sim.config);
    sim.config.processing.max_oscillator_offset_ppm = 100.0;
    let mut both = sim.config.clone();
    both.processing.doppler_side = DopplerSide::Both;
    refused(&both);
    let det = TagDetector::new(&sim.config).unwrap();
    // 6.0 and 6.3 m apart in range only: the second tag's upper harmonic sits in the first's
    // region, 869 Hz away in Doppler.
    let scene = Scene::preset(SceneKind::Indoor, Target::tag(6.0, 0.5))
        .with_more_tags(vec![SceneTag::new(6.3, -1.5, 530.1e3)]);
    let frame = sim.simulate(&scene, 9);
    let all = det
        .detect_all(&cube_from_frame(&frame), &mut det.workspace())
        .unwrap();
    let truths = [
        frame.truth.xy_m.unwrap(),
        frame.truth.more_tags[0].unwrap().xy_m,
    ];
    for (i, o) in all.into_iter().enumerate() {
        let d = found(o);
        let e = (d.x_m - truths[i][0]).hypot(d.y_m - truths[i][1]);
        assert!(e < 0.01, "tag {i}: off by {e} m ({d:?})");
    }
}

/// A walked tag's noiseless fix against its truth: a still tag's bounds (0.2 mm, 0.005°), since
/// the split must cost nothing, and the radial speed within a fiftieth of a fine Doppler bin:
/// half a bin (1.9 Hz) of f_D is 0.012 m/s, the error without the parabolic interpolation, and
/// noiseless only its bias is left (under 5e-5 m/s measured). Prints the errors.
fn assert_walked_fix(what: &str, d: &Detection, t: &caltag::sim::RadarTruth, wavelength_m: f64) {
    let (er, ea) = (
        (d.range_m - t.range_m.unwrap()).abs(),
        (d.azimuth_rad - t.azimuth_rad.unwrap()).abs(),
    );
    let speed = t.doppler_hz * wavelength_m / 2.0;
    let measured = d.radial_speed_mps.expect("the split is measured");
    println!(
        "{what}: range {:.4} mm, azimuth {:.5}°, speed {measured:.6} (truth {speed:.6}) m/s, lower {:?}",
        er * 1e3,
        ea.to_degrees(),
        d.lower_hz
    );
    assert!(
        er < 2e-4 && ea.to_degrees() < 0.005,
        "{what}: {er} m, {ea} rad"
    );
    assert!(
        (measured - speed).abs() < 5e-4,
        "{what}: {measured} vs {speed} m/s"
    );
    assert!(d.lower_hz.is_some(), "{what}: {:?}", d.quality.notes);
}

/// The open scene with the tag at `p`, moving at `v` along its line of sight (m/s, positive away
/// from the radar).
fn walked_scene(p: [f64; 2], v: f64) -> Scene {
    let h = p[0].hypot(p[1]);
    let mut scene = Scene::preset(SceneKind::Open, Target::tag(p[0], p[1]));
    scene.target_velocity_mps = [v * p[0] / h, v * p[1] / h];
    scene
}

/// The paper's radar with float64 output, `noise`, and motion allowed up to 1.5 m/s.
fn walked_sim(sampling: Sampling, noise: Noise) -> RadarSim {
    let mut sim = noiseless(sampling);
    sim.noise = noise;
    sim.config.processing.max_radial_speed_mps = 1.5;
    sim
}

/// A tag carried at walking pace: its harmonics split in Doppler by ±f_D = ±2 v_r / λ (±160 Hz
/// at 1 m/s on the paper's 24 GHz radar, 21 Doppler bins of 15 Hz), and its beats shift by f_D
/// too, which in the half-difference range is f_D × 0.30 mm/Hz = 48 mm. With
/// `max_radial_speed_mps` the lower harmonic is found off the upper's mirror, f_D is measured
/// from the split and taken out: noiseless, walking away, towards and across the line of sight
/// (and standing still), the range and azimuth are as accurate as a still tag's, and the
/// measured radial speed is the truth's.
#[test]
fn a_walked_tag_is_found_with_its_doppler_taken_out_of_the_range() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let sim = walked_sim(sampling, Noise::None);
        let det = TagDetector::new(&sim.config).unwrap();
        let still = TagDetector::new(&noiseless(sampling).config).unwrap();
        for (r, az_deg) in [(3.0, -20.0f64), (6.0, 0.0), (9.5, 35.0)] {
            let az = az_deg.to_radians();
            let p = [r * az.cos(), r * az.sin()];
            let away = [az.cos(), az.sin()];
            for (what, v) in [
                ("away 1 m/s", away),
                ("towards 1.4 m/s", [-1.4 * away[0], -1.4 * away[1]]),
                ("across 1 m/s", [-away[1], away[0]]),
                ("still", [0.0, 0.0]),
            ] {
                let mut scene = Scene::preset(SceneKind::Open, Target::tag(p[0], p[1]));
                scene.target_velocity_mps = v;
                let frame = sim.simulate(&scene, 5 + r as u64);
                let t = &frame.truth;
                let cube = cube_from_frame(&frame);
                let d = found(det.detect(&cube, &mut det.workspace()).unwrap());
                let label = format!("{sampling:?} {r} m {az_deg}° {what}");
                assert_walked_fix(&label, &d, t, sim.config.wavelength_m());
                // The still-tag search finds the upper and misses or mistakes the lower: its
                // range is off by the Doppler's beat shift or by the oscillator's offset.
                if what != "still" && what != "across 1 m/s" {
                    let s = still.detect(&cube, &mut still.workspace()).unwrap();
                    if let TagOutcome::Found(s) = s {
                        assert!(
                            (s.range_m - t.range_m.unwrap()).abs() > 0.02,
                            "{what}: a still-tag search was not fooled ({} m)",
                            s.range_m - t.range_m.unwrap()
                        );
                    }
                }
            }
        }
    }
}

/// A walked tag either side of zero Doppler: 500.2 kHz × 520 µs = 260.104 cycles (ν = +200 Hz),
/// 499.8 kHz its mirror about f_s/4 (ν = −200 Hz). With motion allowed the search keeps to ν's
/// side of zero (the tag's folded 3rd harmonic lies across it, at −3ν). Walking at 1 m/s one way
/// (f_D = ∓160 Hz) puts the upper harmonic at ±40 Hz, inside the ±60 Hz clutter notch, 20 Hz
/// (1.3 Doppler bins) from the notch's edge on ν's side; 1.4 m/s (224 Hz) puts it 24 Hz across
/// zero; the other way, 160 Hz further out. Noiseless, every case is found within the still
/// tag's bounds (0.2 mm, 0.005°) with the speed measured.
#[test]
fn a_walked_tag_either_side_of_zero_doppler_is_found_whichever_way_it_walks() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for f_m in [500.2e3, 499.8e3] {
            let mut sim = walked_sim(sampling, Noise::None);
            sim.config.tags[0].modulation_hz = f_m;
            let nu = sim.config.expected_tag_doppler_hz(f_m);
            assert!((nu.abs() - 200.0).abs() < 0.01, "ν = {nu} Hz");
            let det = TagDetector::new(&sim.config).unwrap();
            for (r, az_deg) in [(4.0, 15.0f64), (8.0, -25.0)] {
                let az = az_deg.to_radians();
                let away = [az.cos(), az.sin()];
                for v in [1.0, -1.0, 1.4, -1.4, 0.0] {
                    let mut scene =
                        Scene::preset(SceneKind::Open, Target::tag(r * away[0], r * away[1]));
                    scene.target_velocity_mps = [v * away[0], v * away[1]];
                    let frame = sim.simulate(&scene, 11 + r as u64);
                    let t = &frame.truth;
                    let what = format!(
                        "{sampling:?} ν {nu:.0} Hz, {r} m {az_deg}°, {v} m/s (f_D {:.0} Hz)",
                        t.doppler_hz
                    );
                    let d = match det
                        .detect(&cube_from_frame(&frame), &mut det.workspace())
                        .unwrap()
                    {
                        TagOutcome::Found(d) => d,
                        TagOutcome::NotFound(n) => panic!("{what}: {n}"),
                    };
                    assert_walked_fix(&what, &d, t, sim.config.wavelength_m());
                }
            }
        }
    }
}

/// Walked away faster than `max_radial_speed_mps` (1.5 m/s) allows, at 1.6 and 2 m/s, the
/// harmonics split by 2 f_D = 512 and 640 Hz, beyond the 480 Hz the lower harmonic's search
/// reaches: the upper is found and the lower is not. The upper alone puts the range off by the
/// Doppler's beat shift, f_D × 0.30 mm/Hz = 77 and 96 mm (76 and 95 mm were reported, flagged
/// only by a note); with motion allowed nothing else can take f_D out, so the tag is refused.
#[test]
fn a_tag_walked_away_faster_than_allowed_is_refused_not_found_off_by_its_doppler() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let sim = walked_sim(sampling, Noise::None);
        let det = TagDetector::new(&sim.config).unwrap();
        for v in [1.6, 2.0] {
            match detect(&det, &sim, &walked_scene([6.5, 2.5], v), 7).0 {
                TagOutcome::NotFound(NotFound::LowerHarmonicMissing { .. }) => {}
                o => panic!("{sampling:?}, away at {v} m/s: {o:?}"),
            }
        }
    }
}

/// Walked towards faster than `max_radial_speed_mps` (1.5 m/s) allows, at 1.6 to 3 m/s, the
/// upper harmonic sits at ν + f_D = −56 to −280 Hz, in the clutter notch or across zero where
/// the lane does not look, and 2 f_D beyond the 480 Hz the search from the lower reaches. The
/// lower, at ν − f_D (real) or −ν + f_D (complex), is in the lane; the strongest cell left in
/// the upper's is the tag's own 5th or −3rd harmonic folded by sampling, (4 f_m − f_s) = 800 Hz
/// and 4ν = 800 Hz from the upper, over 12 dB below the lower. Paired with the lower it was
/// reported found, 11.5 mm (1.6–2.2 m/s) or 290 mm (2.5–4 m/s) off with a radial speed of the
/// wrong sign; it is refused, naming the lower harmonic the truth puts at ν − f_D, noiseless and
/// at −20 dB per sample (where the upper's region often holds nothing above threshold and the
/// lower is searched alone; complex sampling at 2.5 m/s still puts the folded harmonic over it).
#[test]
fn a_tag_walked_towards_faster_than_allowed_is_refused_not_found_on_its_folded_harmonic() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for noise in [Noise::None, Noise::SnrDb(-20.0)] {
            let sim = walked_sim(sampling, noise);
            let det = TagDetector::new(&sim.config).unwrap();
            let nu = sim.config.tag_lane_hz(&sim.config.tags[0]).0;
            // Two fine Doppler bins: the lower's cell is the peak's, not refined.
            let c = &sim.config;
            let tol = 2.0 / (c.processing.doppler_fft_size as f64 * c.chirp_interval_s);
            for v in [1.6, 2.0, 2.5, 3.0] {
                for seed in 0..3 {
                    let (o, t) = detect(&det, &sim, &walked_scene([6.5, 2.5], -v), 40 + seed);
                    let what = format!("{sampling:?}, {noise:?}, towards at {v} m/s, seed {seed}");
                    let lower_doppler = match sampling {
                        Sampling::Real => nu - t.doppler_hz,
                        Sampling::Complex => -nu + t.doppler_hz,
                    };
                    match o {
                        TagOutcome::NotFound(NotFound::UpperHarmonicMissing {
                            doppler_hz,
                            lower_db,
                            peak_db,
                            ..
                        }) => {
                            assert!(
                                sim.config.doppler_gap_hz(doppler_hz, lower_doppler) <= tol,
                                "{what}: lower at {doppler_hz} Hz, truth {lower_doppler} Hz"
                            );
                            // The upper's region peaks more than the harmonics can differ
                            // (`lower_harmonic_max_drop_db`, 12 dB) below the lower.
                            assert!(lower_db - peak_db > 12.0, "{what}: {lower_db} vs {peak_db}");
                            if noise != Noise::None {
                                // In noise the lower stands over the same median as the
                                // upper of the same tag walked away at an allowed speed: the
                                // two harmonics' powers differ by the IF filter's slope, a dB.
                                let away = walked_scene([6.5, 2.5], 1.4);
                                let snr = found(detect(&det, &sim, &away, 40 + seed).0).snr_db;
                                println!("{what}: lower {lower_db:.2} dB, away {snr:.2} dB");
                                assert!(
                                    (lower_db - snr).abs() < 2.0,
                                    "{what}: {lower_db} vs {snr}"
                                );
                            }
                        }
                        o => panic!("{what}: {o:?}"),
                    }
                }
            }
        }
    }
}

/// The search decides on power ratios alone (the SNR over the region's median, the drop between
/// the harmonics), so a cube in other units, volts instead of ADC counts or normalised to full
/// scale, gives the same outcome. Scaled by 2⁻³⁰ and 2¹⁰ (exact in floating point, the map's
/// powers by 2⁻⁶⁰ and 2²⁰), walked towards into the notch (1.4 m/s: the upper searched again
/// from the lower), towards too fast (2 m/s: refused), away and still, real and complex,
/// noiseless and at −20 dB per sample: the same outcome, range, azimuth and SNR.
#[test]
fn a_detection_does_not_depend_on_the_cube_s_units() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        for noise in [Noise::None, Noise::SnrDb(-20.0)] {
            let sim = walked_sim(sampling, noise);
            let det = TagDetector::new(&sim.config).unwrap();
            let mut ws = det.workspace();
            for v in [-1.4, -2.0, 1.0, 0.0] {
                let what = format!("{sampling:?}, {noise:?}, {v} m/s");
                let mut outcomes = Vec::new();
                let mut f = sim.simulate(&walked_scene([6.5, 2.5], v), 11);
                let counts = f.data.clone();
                for scale in [1.0, 2f64.powi(-30), 2f64.powi(10)] {
                    f.data = counts.clone();
                    match &mut f.data {
                        NpyData::F64(x) => x.iter_mut().for_each(|x| *x *= scale),
                        NpyData::C128(x) => x.iter_mut().for_each(|x| *x *= scale),
                        other => panic!("{what}: float64 output expected, not {other:?}"),
                    }
                    outcomes.push(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
                }
                let same = |a: &TagOutcome, b: &TagOutcome| match (a, b) {
                    (TagOutcome::Found(a), TagOutcome::Found(b)) => {
                        (a.range_m - b.range_m).abs() < 1e-9
                            && (a.azimuth_rad - b.azimuth_rad).abs() < 1e-9
                            && (a.snr_db - b.snr_db).abs() < 1e-9
                    }
                    (TagOutcome::NotFound(a), TagOutcome::NotFound(b)) => a.reason() == b.reason(),
                    _ => false,
                };
                match &outcomes[0] {
                    TagOutcome::Found(_) if v > -1.5 => {}
                    TagOutcome::NotFound(NotFound::UpperHarmonicMissing { .. }) if v < -1.5 => {}
                    o => panic!("{what}: {o:?}"),
                }
                for o in &outcomes[1..] {
                    assert!(same(&outcomes[0], o), "{what}: {:?} vs {o:?}", outcomes[0]);
                }
            }
        }
    }
}

/// Walking away at 1 m/s in noise (−20 dB per sample, 200 frames): the range and azimuth RMSE
/// stay within the still tag's bounds of the Cramér–Rao bound (range 0.8–1.6×, azimuth
/// 0.8–1.2×, see `noisy_rmse_is_near_the_cramer_rao_bound`). The Doppler taken out of the range
/// adds little: f_D is measured over the frame's 67 ms of slow time, the beat over a chirp's
/// 0.5 ms, so its error in Hz is about a hundredth of the beat's.
#[test]
fn a_walked_tag_in_noise_stays_near_the_cramer_rao_bound() {
    let mut sim = RadarSim::paper();
    sim.config.processing.max_radial_speed_mps = 1.5;
    sim.noise = Noise::SnrDb(-20.0);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let scene = walked_scene([6.5, 2.5], 1.0);
    let (mut se_r, mut se_a, mut se_v) = (0.0, 0.0, 0.0);
    let mut bound = None;
    let trials = 200;
    for seed in 0..trials {
        let f = sim.simulate(&scene, 20_000 + seed);
        bound = crb::tag_bounds(&sim.config, &f.truth);
        let d = found(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
        se_r += (d.range_m - f.truth.range_m.unwrap()).powi(2);
        se_a += (d.azimuth_rad - f.truth.azimuth_rad.unwrap()).powi(2);
        se_v += (d.radial_speed_mps.unwrap() - 1.0).powi(2);
    }
    let b = bound.unwrap();
    let n = trials as f64;
    let (rmse_r, rmse_a, rmse_v) = ((se_r / n).sqrt(), (se_a / n).sqrt(), (se_v / n).sqrt());
    println!(
        "walked 1 m/s, −20 dB: range RMSE {:.3} mm (×{:.2} CRB), azimuth {:.4}° (×{:.2}), speed {:.4} m/s",
        rmse_r * 1e3,
        rmse_r / b.range_m,
        rmse_a.to_degrees(),
        rmse_a / b.azimuth_rad,
        rmse_v
    );
    assert!(
        (0.8..=1.6).contains(&(rmse_r / b.range_m)),
        "range RMSE {rmse_r} vs CRB {}",
        b.range_m
    );
    assert!(
        (0.8..=1.2).contains(&(rmse_a / b.azimuth_rad)),
        "azimuth RMSE {rmse_a} vs CRB {}",
        b.azimuth_rad
    );
    // Without the parabolic interpolation the error would reach half a fine Doppler bin
    // (1.9 Hz, 0.012 m/s); with it, the log-parabola's bias on a Hann peak (hundredths of a
    // bin) and the noise's share leave 0.0007 m/s measured: bounded at about twice that.
    assert!(rmse_v < 0.0015, "speed RMSE {rmse_v} m/s");
}

/// Walked towards the radar at 1.25 m/s the paper's tag's upper harmonic sits at ν + f_D =
/// 200 − 200 = 0 Hz, in the middle of the ±60 Hz clutter notch the search leaves out; at 1.4 m/s
/// it is 24 Hz across zero, in the notch and on the side the walked search does not look. At
/// −20 dB per sample nothing in the upper's region is then above threshold (every frame was
/// lost, at 1.1–1.5 m/s, under either sampling), while the lower harmonic, at ν − f_D = 400 Hz
/// (real; complex: −400 Hz), stands clear. Found from the lower, every frame is found and the
/// errors stay within the still tag's bounds of the Cramér–Rao bound (range 0.8–1.6×, azimuth
/// 0.8–1.2×, see `noisy_rmse_is_near_the_cramer_rao_bound`; 1.11–1.33× and 0.93–1.01× measured
/// over 200 frames a case), pooled over the four cases' 400 frames.
#[test]
fn a_tag_walked_towards_the_radar_into_the_clutter_notch_in_noise_is_found_from_its_lower_harmonic()
{
    let trials = 100;
    let (mut sum_r, mut sum_a) = (0.0, 0.0);
    let mut cases = 0.0;
    for sampling in [Sampling::Real, Sampling::Complex] {
        for v in [1.25, 1.4] {
            let mut sim = RadarSim::paper();
            sim.config.sampling = sampling;
            sim.config.processing.max_radial_speed_mps = 1.5;
            sim.noise = Noise::SnrDb(-20.0);
            let nu = sim
                .config
                .expected_tag_doppler_hz(sim.config.tags[0].modulation_hz);
            let det = TagDetector::new(&sim.config).unwrap();
            let mut ws = det.workspace();
            let scene = walked_scene([6.5, 2.5], -v);
            let (mut se_r, mut se_a, mut snr_notch) = (0.0, 0.0, 0.0);
            let mut bound = None;
            for seed in 0..trials {
                let f = sim.simulate(&scene, 30_000 + seed);
                let upper_hz = nu + f.truth.doppler_hz;
                assert!(
                    upper_hz.abs() < sim.config.tags[0].min_doppler_hz,
                    "{v} m/s: the upper harmonic at {upper_hz} Hz is outside the notch"
                );
                bound = crb::tag_bounds(&sim.config, &f.truth);
                let d = match det.detect(&cube_from_frame(&f), &mut ws).unwrap() {
                    TagOutcome::Found(d) => d,
                    TagOutcome::NotFound(n) => panic!("{sampling:?} {v} m/s, seed {seed}: {n}"),
                };
                se_r += (d.range_m - f.truth.range_m.unwrap()).powi(2);
                se_a += (d.azimuth_rad - f.truth.azimuth_rad.unwrap()).powi(2);
                if seed < 10 {
                    snr_notch += d.snr_db / 10.0;
                }
            }
            // The SNR reported is the upper harmonic's over the region's median, as for the
            // same tag walked away at the same speed (its upper at ν + f_D = 400–424 Hz, found
            // directly), with the same frames' noise; the beats differ by 2 f_D (400–450 Hz of a
            // 1953 Hz range bin), so the Hann window's scalloping (up to 1.42 dB) sets the
            // bound, 2 dB.
            let scene = walked_scene([6.5, 2.5], v);
            let mut snr_direct = 0.0;
            for seed in 0..10 {
                let f = sim.simulate(&scene, 30_000 + seed);
                let d = found(det.detect(&cube_from_frame(&f), &mut ws).unwrap());
                snr_direct += d.snr_db / 10.0;
            }
            println!(
                "{sampling:?}, {v} m/s: SNR {snr_notch:.2} dB towards, {snr_direct:.2} dB away"
            );
            assert!(
                (snr_notch - snr_direct).abs() < 2.0,
                "{sampling:?} {v} m/s: SNR {snr_notch} dB from the lower, {snr_direct} dB direct"
            );
            let b = bound.unwrap();
            let n = trials as f64;
            let (x_r, x_a) = (
                (se_r / n).sqrt() / b.range_m,
                (se_a / n).sqrt() / b.azimuth_rad,
            );
            println!(
                "{sampling:?}, towards {v} m/s, −20 dB: range ×{x_r:.2} CRB, azimuth ×{x_a:.2}"
            );
            sum_r += x_r * x_r;
            sum_a += x_a * x_a;
            cases += 1.0;
        }
    }
    let (x_r, x_a) = ((sum_r / cases).sqrt(), (sum_a / cases).sqrt());
    assert!((0.8..=1.6).contains(&x_r), "range RMSE ×{x_r} CRB");
    assert!((0.8..=1.2).contains(&x_a), "azimuth RMSE ×{x_a} CRB");
}

/// A strong tag's folded harmonic in an absent tag's region: the 380.1 kHz tag's 7th harmonic
/// image, 7 f_m − f_b = 2652.3 kHz for a tag at 2.5 m, folds about the 2 MHz sample rate to
/// 652.3 kHz, 32 kHz (9.4 m) into 620.3 kHz's region. Searched alone (one tag's config, no other
/// tag to blame), the ghost is taken for a tag there; searched with both, the ghost check leaves
/// 620.3 kHz not found, naming the harmonic that hides its region, and keeps 380.1 kHz.
#[test]
fn a_folded_harmonic_of_a_strong_tag_is_not_taken_for_an_absent_one() {
    let mut sim = RadarSim::paper();
    sim.config = with_tags(&sim.config, &[380.1e3, 620.3e3]);
    let scene = Scene::preset(SceneKind::Open, Target::tag(2.5, 0.3));
    let frame = sim.simulate(&scene, 9);
    let cube = cube_from_frame(&frame);
    let alone = with_tags(&sim.config, &[620.3e3]);
    let single = TagDetector::new(&alone).unwrap();
    let ghost = found(single.detect(&cube, &mut single.workspace()).unwrap());
    println!(
        "the ghost, searched alone: {:.2} m at {:.1}°",
        ghost.range_m,
        ghost.azimuth_rad.to_degrees()
    );
    assert!((ghost.range_m - 9.4).abs() < 0.3, "{ghost:?}");
    // Also with a range bias (cable and IF delay, here 1 m, the config correcting it): the
    // ghost lies where the beat is, which the bias moves by 3.4 range bins.
    for bias_m in [0.0, 1.0] {
        let mut sim = sim.clone();
        sim.range_bias_m = bias_m;
        sim.config.range_bias_m = bias_m;
        let frame = sim.simulate(&scene, 9);
        let det = TagDetector::new(&sim.config).unwrap();
        let all = det
            .detect_all(&cube_from_frame(&frame), &mut det.workspace())
            .unwrap();
        let real = found(all[0].clone());
        assert!(
            (real.range_m - frame.truth.range_m.unwrap()).abs() < 0.005,
            "bias {bias_m} m: {real:?}"
        );
        match &all[1] {
            TagOutcome::NotFound(
                n @ NotFound::HiddenByHarmonic {
                    harmonic,
                    of_modulation_hz,
                    beat_hz,
                    ..
                },
            ) => {
                assert_eq!((harmonic.abs(), *of_modulation_hz), (7, 380.1e3), "{n}");
                // 7 f_m − f_b less the 2 MHz sample rate, f_b the real tag's beat.
                let f_b = (real.range_m + bias_m) / det.config().metres_per_hz();
                let want = 7.0 * 380.1e3 - f_b - 2e6;
                assert!((beat_hz - want).abs() < 1e3, "{beat_hz} Hz against {want}");
                println!("bias {bias_m} m: {n}");
            }
            other => panic!("bias {bias_m} m: {other:?}"),
        }
    }
    let det = TagDetector::new(&sim.config).unwrap();
    // A real 620.3 kHz tag on the ghost's range, 23 dB weaker than the 380.1 kHz tag by the
    // radar equation ((9.4 / 2.5)⁴) against its 7th harmonic's 17 dB: where its cells stay
    // clear of the harmonic's it is found, with a note, else named as hidden by it; never the
    // harmonic taken for it, never "nothing above threshold".
    let mut hidden = 0;
    for az in [0.3f64.atan2(2.5), -0.13, 0.25] {
        let scene = scene
            .clone()
            .with_more_tags(vec![caltag::sim::SceneTag::new(
                ghost.range_m * az.cos(),
                ghost.range_m * az.sin(),
                620.3e3,
            )]);
        let frame = sim.simulate(&scene, 9);
        let all = det
            .detect_all(&cube_from_frame(&frame), &mut det.workspace())
            .unwrap();
        let truth = frame.truth.more_tags[0].unwrap().xy_m;
        match &all[1] {
            TagOutcome::Found(d) => {
                let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
                println!("az {:.1}°: found {e:.4} m off", az.to_degrees());
                // The three-tag bound (one tag in the cluttered hall: worst of 200 6.7 mm).
                assert!(e < 0.01, "az {az}: {e} m off");
                assert_eq!(d.quality.verdict, Verdict::Degraded);
                assert!(
                    d.quality.notes[0].contains("harmonic -7"),
                    "{:?}",
                    d.quality
                );
            }
            TagOutcome::NotFound(n) => {
                println!("az {:.1}°: {n}", az.to_degrees());
                assert!(
                    matches!(n, NotFound::HiddenByHarmonic { harmonic: -7, .. }),
                    "{n:?}"
                );
                hidden += 1;
            }
        }
    }
    // Measured: found at 6.8° (1.7 mm) and 14.3° (5.8 mm), hidden at −7.4°.
    assert!(hidden >= 1, "no placement exercised the hidden case");
}

/// A tag stronger than another tag's folded harmonic that lands on its beat: the harmonic's main
/// lobe spans ±2 coarse Doppler bins (Hann, 128 chirps: 15 Hz each) and the ghost check reaches
/// ±3 (45 Hz). The 380.1 kHz tag at 2.5 m puts its −7th image (7 f_m − f_b folded about 2 MHz,
/// conjugated) at 652.3 kHz and 7ν, ν its Doppler; a second tag, 5 dB above that image, is put
/// on that beat at 7ν + δ by its modulation (a static tag's Doppler is f_m aliased by the chirp
/// rate). 100 Hz and more away in Doppler it is found as a clean tag; 30 Hz away, inside the
/// lobe, it is flagged (degraded, the harmonic named) or named hidden, never passed as clean.
#[test]
fn a_tag_on_a_folded_harmonic_s_beat_is_flagged_only_within_its_doppler_lobe() {
    let base = RadarSim::paper().config;
    let (t_c, fs) = (base.chirp_interval_s, base.sample_rate_hz);
    let prf = 1.0 / t_c;
    let wrap = |x: f64| x - prf * (x / prf).round();
    let (f0, xy0) = (380.1e3, [2.5, 0.3]);
    let r0 = f64::hypot(xy0[0], xy0[1]);
    let ghost_beat = 7.0 * f0 - r0 / base.metres_per_hz() - fs;
    let ghost_doppler = wrap(7.0 * wrap(f0));
    for delta_hz in [-300.0, -100.0, -30.0, 30.0, 100.0, 300.0] {
        let f_i = 636e3 + wrap(ghost_doppler + delta_hz - wrap(636e3));
        let mut sim = RadarSim::paper();
        sim.config = with_tags(&base, &[f0, f_i]);
        let det = TagDetector::new(&sim.config).unwrap();
        let r_i = (ghost_beat - f_i) * det.config().metres_per_hz();
        let scene =
            Scene::preset(SceneKind::Open, Target::tag(xy0[0], xy0[1])).with_more_tags(vec![
                caltag::sim::SceneTag::new(r_i * 0.2f64.cos(), r_i * 0.2f64.sin(), f_i),
            ]);
        let frame = sim.simulate(&scene, 9);
        let all = det
            .detect_all(&cube_from_frame(&frame), &mut det.workspace())
            .unwrap();
        let truth = frame.truth.more_tags[0].unwrap().xy_m;
        let what = format!("{f_i:.0} Hz at {r_i:.3} m, {delta_hz} Hz off the harmonic's Doppler");
        let inside = delta_hz.abs() < 45.0;
        match &all[1] {
            TagOutcome::Found(d) => {
                let e = (d.x_m - truth[0]).hypot(d.y_m - truth[1]);
                println!(
                    "{what}: {:?}, {e:.4} m off, {:?}",
                    d.quality.verdict, d.quality.notes
                );
                // The three-tag bound (one tag in the cluttered hall: worst of 200 6.7 mm).
                assert!(e < 0.01, "{what}: {e} m off");
                if inside {
                    assert_eq!(d.quality.verdict, Verdict::Degraded, "{what}");
                    assert!(
                        d.quality.notes[0].contains("harmonic -7"),
                        "{what}: {:?}",
                        d.quality
                    );
                    // Each range bin masked around a ghost loses its ±3 coarse Doppler cells
                    // (GHOST_REACH): the count named is a positive multiple of 7.
                    let masked: usize = d.quality.notes[0]
                        .split("; ")
                        .nth(1)
                        .and_then(|n| n.split(' ').next())
                        .and_then(|n| n.parse().ok())
                        .unwrap_or_else(|| panic!("{what}: {:?}", d.quality.notes));
                    assert!(
                        masked > 0 && masked.is_multiple_of(7),
                        "{what}: {masked} cells"
                    );
                } else {
                    assert_eq!(d.quality.verdict, Verdict::Good, "{what}: {:?}", d.quality);
                    assert!(d.quality.notes.is_empty(), "{what}: {:?}", d.quality);
                }
            }
            TagOutcome::NotFound(n) => {
                println!("{what}: {n}");
                assert!(inside, "{what}: {n}");
                assert!(
                    matches!(n, NotFound::HiddenByHarmonic { harmonic: -7, .. }),
                    "{n:?}"
                );
            }
        }
    }
}

/// The dashboard's picture of a frame: the brightest searched cell is where the detector put
/// the upper harmonic, the lower one sits on its mirror, zero Doppler lies outside the search,
/// and the whole stays under the 64 KB a stored detection may spend on it.
#[test]
fn the_region_map_shows_the_harmonics_found_inside_the_search_outline() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let mut sim = RadarSim::paper();
        sim.config.sampling = sampling;
        let det = TagDetector::new(&sim.config).unwrap();
        let mut ws = det.workspace();
        let frame = sim.simulate(
            &Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0)),
            3,
        );
        let cube = cube_from_frame(&frame);
        let outcome = det.detect(&cube, &mut ws).unwrap();
        let d = match &outcome {
            TagOutcome::Found(d) => d.clone(),
            TagOutcome::NotFound(n) => panic!("{sampling:?}: {n}"),
        };
        let map = det.region_map(&mut ws, 0, &outcome);
        let json = serde_json::to_vec(&map).unwrap();
        assert!(json.len() <= 64 * 1024, "{} bytes", json.len());
        let (rows, cols) = (map.beat_hz.len(), map.doppler_hz.len());
        assert!(
            rows > 4 && rows <= 64 && cols > 4 && cols <= 64,
            "{rows} × {cols}"
        );
        assert_eq!(map.power_db.len(), rows);
        assert!(map.power_db.iter().all(|r| r.len() == cols));
        assert!(map.doppler_hz.windows(2).all(|w| w[0] < w[1]));
        assert!(map.beat_hz.windows(2).all(|w| w[0] < w[1]));
        // Brightest cell of the searched part of the map.
        let searched = |r: usize, k: usize| {
            let b = map.beat_hz[r];
            let f = map.doppler_hz[k];
            b >= map.search.beat_hz[0]
                && b <= map.search.beat_hz[1]
                && map.search.doppler_hz.iter().any(|i| f >= i[0] && f <= i[1])
        };
        let mut best = (0, 0, f32::MIN);
        for r in 0..rows {
            for k in 0..cols {
                if searched(r, k) && map.power_db[r][k] > best.2 {
                    best = (r, k, map.power_db[r][k]);
                }
            }
        }
        let nearest = |axis: &[f64], v: f64| {
            (0..axis.len())
                .min_by(|&a, &b| (axis[a] - v).abs().total_cmp(&(axis[b] - v).abs()))
                .unwrap()
        };
        let upper = &map.harmonics[0];
        assert_eq!(upper.harmonic, "upper");
        assert_eq!(upper.beat_hz, d.upper_cell.beat_hz);
        // One pooled cell either way: pooling by maximum moves a peak by at most that.
        let (ur, uk) = (
            nearest(&map.beat_hz, upper.beat_hz),
            nearest(&map.doppler_hz, upper.doppler_hz),
        );
        assert!(
            best.0.abs_diff(ur) <= 1 && best.1.abs_diff(uk) <= 1,
            "{sampling:?}: brightest searched cell {best:?}, upper at row {ur} col {uk}"
        );
        // The tag's range is the upper harmonic's row read as a range.
        assert!(
            (map.range_m[ur] - d.range_m).abs() < 0.5,
            "{sampling:?}: row range {} vs {}",
            map.range_m[ur],
            d.range_m
        );
        let lower = map
            .harmonics
            .iter()
            .find(|m| m.harmonic == "lower")
            .unwrap();
        let expected_lower = match sampling {
            Sampling::Real => 2.0 * d.modulation_hz - upper.beat_hz,
            Sampling::Complex => upper.beat_hz - 2.0 * d.modulation_hz,
        };
        let df = sim.config.sample_rate_hz / sim.config.processing.range_fft_size as f64;
        assert!(
            (lower.beat_hz - expected_lower).abs() < 3.0 * df,
            "{sampling:?}: lower at {} Hz, expected {expected_lower}",
            lower.beat_hz
        );
        assert!(
            map.beat_hz.first().unwrap() <= &lower.beat_hz
                && map.beat_hz.last().unwrap() >= &lower.beat_hz,
            "the lower harmonic's band is in the map"
        );
        // Zero Doppler (where anything static would be) is never searched, and the upper
        // harmonic stands above the map's noise by at least the detection threshold.
        assert!(
            !map.search
                .doppler_hz
                .iter()
                .any(|i| i[0] <= 0.0 && i[1] >= 0.0)
        );
        assert!(
            upper.power_db >= sim.config.processing.detection_threshold_db,
            "{sampling:?}: upper at {} dB above the median",
            upper.power_db
        );
        // Without a tag, nothing is marked.
        let empty = sim.simulate(&Scene::preset(SceneKind::Cluttered, Target::None), 4);
        let none = det.detect(&cube_from_frame(&empty), &mut ws).unwrap();
        assert!(det.region_map(&mut ws, 0, &none).harmonics.is_empty());
    }
}

/// `processing.subarray_len` may be set up to `samples_per_chirp` (992 here), far above the
/// decimated sequence's length: MUSIC then takes the whole sequence as its one subarray, not an
/// error. Noiseless, within a still tag's bounds (0.2 mm, 0.005°).
#[test]
fn the_longest_subarray_the_config_allows_is_clamped_to_the_decimated_sequence() {
    for sampling in [Sampling::Real, Sampling::Complex] {
        let mut sim = noiseless(sampling);
        sim.config.processing.subarray_len = Some(sim.config.samples_per_chirp);
        let det = TagDetector::new(&sim.config).unwrap();
        let scene = Scene::preset(SceneKind::Open, Target::tag(6.0, 1.0));
        let (o, t) = detect(&det, &sim, &scene, 3);
        let d = found(o);
        let (er, ea) = (
            (d.range_m - t.range_m.unwrap()).abs(),
            (d.azimuth_rad - t.azimuth_rad.unwrap()).abs(),
        );
        println!(
            "{sampling:?}: range {:.5} mm, azimuth {:.6}°",
            er * 1e3,
            ea.to_degrees()
        );
        assert!(
            er < 2e-4 && ea.to_degrees() < 0.005,
            "{sampling:?}: {er} m, {ea} rad"
        );
    }
}
