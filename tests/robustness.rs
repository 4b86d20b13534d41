//! Property tests: arbitrary bytes to the `.npy` reader and arbitrary shapes and contents to
//! the radar pipeline must give errors or outcomes, never panics.

use caltag::formats::npy::{self, NpyArray, NpyData};
use caltag::radar::corner::{CornerDetector, CornerWindow};
use caltag::radar::{Cube, RadarConfig, TagDetector};
use proptest::prelude::*;

fn header(descr: &str, shape: &str) -> Vec<u8> {
    let h = format!("{{'descr': '{descr}', 'fortran_order': False, 'shape': ({shape}), }}\n");
    let mut b = b"\x93NUMPY\x01\x00".to_vec();
    b.extend_from_slice(&(h.len() as u16).to_le_bytes());
    b.extend_from_slice(h.as_bytes());
    b
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(500))]

    #[test]
    fn npy_reader_never_panics_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = npy::read(&bytes);
    }

    #[test]
    fn npy_reader_never_panics_after_a_valid_preamble(
        tail in proptest::collection::vec(any::<u8>(), 0..256),
        cut in 0usize..80,
    ) {
        let mut b = header("<i2", "8, 128, 992");
        b.truncate(b.len().saturating_sub(cut));
        b.extend_from_slice(&tail);
        let _ = npy::read(&b);
        let mut b = b"\x93NUMPY\x03\x00".to_vec();
        b.extend_from_slice(&tail);
        let _ = npy::read(&b);
    }

    #[test]
    fn npy_reader_handles_random_shapes(dims in proptest::collection::vec(0usize..1usize << 40, 0..5)) {
        let shape: Vec<String> = dims.iter().map(|d| d.to_string()).collect();
        let b = header("<f4", &format!("{},", shape.join(", ")));
        prop_assert!(npy::read(&b).is_err() || dims.iter().product::<usize>() == 0 || dims.is_empty());
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(40))]

    #[test]
    fn pipeline_never_panics_on_random_shapes_and_samples(
        antennas in 1usize..6,
        chirps in 1usize..40,
        samples in 1usize..300,
        cfg_antennas in 2usize..6,
        cfg_chirps in 4usize..40,
        cfg_samples in 16usize..300,
        scale in prop_oneof![Just(0.0f32), Just(1.0), Just(3.0e4), Just(1.0e30)],
        seed in any::<u64>(),
        matching in any::<bool>(),
    ) {
        let (antennas, chirps, samples) = if matching { (cfg_antennas, cfg_chirps, cfg_samples) } else { (antennas, chirps, samples) };
        let mut config = RadarConfig::paper();
        config.rx_antennas = cfg_antennas;
        config.chirps_per_frame = cfg_chirps;
        config.samples_per_chirp = cfg_samples;
        config.chirp_interval_s = cfg_samples as f64 / config.sample_rate_hz * 1.05;
        config.tag.max_range_m = 1.0;
        config.processing.range_fft_size = cfg_samples.next_power_of_two().max(16);
        config.processing.doppler_fft_size = cfg_chirps.next_power_of_two().max(4);
        config.processing.angle_snapshot_groups = 2.min(cfg_chirps);
        let n = antennas * chirps * samples;
        let mut x = seed;
        let data: Vec<f32> = (0..n).map(|_| {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((x >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * scale
        }).collect();
        let array = NpyArray { shape: vec![antennas, chirps, samples], data: NpyData::F32(data) };
        let Ok(det) = TagDetector::new(&config) else {
            prop_assert!(cfg_samples < 200, "a long chirp must validate");
            return Ok(());
        };
        match Cube::from_npy(array, &config) {
            Ok(cube) => {
                let _ = det.detect(&cube, &mut det.workspace()).unwrap();
                let corner = CornerDetector::new(&config).unwrap();
                let w = CornerWindow { range_m: 0.5, azimuth_rad: 0.1, range_width_m: 0.4, azimuth_width_rad: 0.5 };
                let _ = corner.detect(&cube, &w).unwrap();
            }
            Err(_) => prop_assert!(antennas != cfg_antennas || chirps != cfg_chirps || samples != cfg_samples),
        }
    }
}

fn sample_cloud_message(n: usize, step: u32) -> caltag::formats::cdr::PointCloud2 {
    let xyz: Vec<[f64; 3]> = (0..n).map(|k| [k as f64, -(k as f64), 0.5]).collect();
    let inten: Vec<f64> = (0..n).map(|k| k as f64).collect();
    caltag::formats::cdr::cloud_message(&xyz, Some(&inten), step, false)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    #[test]
    fn cdr_decoder_never_panics_on_random_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let _ = caltag::lidar::PointCloud::from_pointcloud2(&bytes);
    }

    /// Random bytes overwritten anywhere in a valid message: an error or a cloud, never a panic.
    #[test]
    fn cdr_decoder_never_panics_on_corrupted_messages(
        n in 0usize..40,
        big in any::<bool>(),
        edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
    ) {
        let mut bytes = caltag::formats::cdr::encode_pointcloud2(&sample_cloud_message(n, 16), big);
        let len = bytes.len();
        for (at, v) in edits {
            bytes[at % len] = v;
        }
        if let Ok(m) = caltag::formats::cdr::decode_pointcloud2(&bytes) {
            let _ = m.points();
        }
    }

    /// Every proper prefix of a message is refused as truncated.
    #[test]
    fn truncated_cdr_messages_are_refused(n in 0usize..40, cut in any::<usize>(), big in any::<bool>()) {
        let bytes = caltag::formats::cdr::encode_pointcloud2(&sample_cloud_message(n, 16), big);
        let cut = cut % bytes.len();
        let r = caltag::formats::cdr::decode_pointcloud2(&bytes[..cut]);
        prop_assert!(r.is_err(), "a {cut}-byte prefix of {} decoded", bytes.len());
    }

    /// A row_step or point_step that does not fit the data or the fields is refused.
    #[test]
    fn lying_steps_are_refused(
        n in 1usize..40,
        row_step in prop_oneof![0u32..1000, any::<u32>()],
        point_step in prop_oneof![0u32..64, any::<u32>()],
    ) {
        let mut m = sample_cloud_message(n, 16);
        m.row_step = row_step;
        m.point_step = point_step;
        let fits = point_step >= 16
            && (row_step as u64) >= n as u64 * point_step as u64
            && (row_step as u64) <= m.data.len() as u64;
        let r = caltag::formats::cdr::decode_pointcloud2(&caltag::formats::cdr::encode_pointcloud2(&m, false));
        prop_assert_eq!(r.is_ok(), fits, "row_step {} point_step {}", row_step, point_step);
    }
}

/// Processing settings that would make every frame cost seconds, or the detector's setup loop
/// for minutes (1e15 ppm walks 5e11 candidate bins), are refused when the config is checked,
/// naming the setting; the finest settings the resolution experiment uses stay valid.
#[test]
fn processing_settings_of_unbounded_cost_are_refused_naming_the_setting() {
    type Edit = fn(&mut RadarConfig);
    let refused: [(&str, Edit); 8] = [
        ("processing.max_oscillator_offset_ppm", |c| {
            c.processing.max_oscillator_offset_ppm = 1e15
        }),
        ("processing.max_oscillator_offset_ppm", |c| {
            c.processing.max_oscillator_offset_ppm = 1e308
        }),
        ("processing.max_oscillator_offset_ppm", |c| {
            c.processing.max_oscillator_offset_ppm = 10_001.0
        }),
        ("processing.music_range_grid_m", |c| {
            c.processing.music_range_grid_m = 2e-7
        }),
        ("processing.music_angle_grid_rad", |c| {
            c.processing.music_angle_grid_rad = 1e-7
        }),
        ("processing.range_fft_size", |c| {
            c.processing.range_fft_size = 1 << 20
        }),
        ("processing.doppler_fft_size", |c| {
            c.processing.doppler_fft_size = 1 << 20
        }),
        ("processing.subarray_len", |c| {
            c.processing.subarray_len = Some(1 << 40)
        }),
    ];
    for (field, edit) in refused {
        let mut c = RadarConfig::paper();
        edit(&mut c);
        let e = TagDetector::new(&c)
            .err()
            .unwrap_or_else(|| panic!("{field}: accepted"));
        assert_eq!(e.field, field, "{e:?}");
        assert!(c.validate().is_err());
    }
    let accepted: [Edit; 4] = [
        |_| {},
        |c| c.processing.max_oscillator_offset_ppm = 10_000.0,
        |c| c.processing.music_range_grid_m = 1e-4,
        |c| {
            c.processing.music_range_grid_m = 0.005;
            c.processing.music_angle_grid_rad = 0.001f64.to_radians();
        },
    ];
    for edit in accepted {
        let mut c = RadarConfig::paper();
        edit(&mut c);
        let ratio = c.cost().total_s() / c.reference_cost().total_s();
        assert!(
            TagDetector::new(&c).is_ok(),
            "{:?} ({ratio:.1}×)",
            c.processing
        );
    }
    assert_eq!(
        RadarConfig::paper().cost(),
        RadarConfig::paper().reference_cost()
    );
}
