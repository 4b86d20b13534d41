//! Property tests: arbitrary bytes to the `.npy` reader and arbitrary shapes and contents to
//! the radar pipeline must give errors or outcomes, never panics.

use caltag::formats::npy::{self, NpyArray, NpyData};
use caltag::radar::corner::{CornerDetector, CornerWindow};
use caltag::radar::{Cube, RadarConfig, TagDetector};
use proptest::prelude::*;

/// Counts the bytes this thread holds, and their peak, so a property can bound what decoding
/// a payload allocates (another test's thread does not count).
mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    pub struct Counting;

    thread_local! {
        static NOW: Cell<usize> = const { Cell::new(0) };
        static PEAK: Cell<usize> = const { Cell::new(0) };
    }

    fn add(n: usize) {
        let _ = NOW.try_with(|now| {
            let v = now.get() + n;
            now.set(v);
            let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
        });
    }

    fn sub(n: usize) {
        let _ = NOW.try_with(|now| now.set(now.get().saturating_sub(n)));
    }

    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            let p = unsafe { System.alloc(layout) };
            if !p.is_null() {
                add(layout.size());
            }
            p
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            unsafe { System.dealloc(ptr, layout) };
            sub(layout.size());
        }
        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
            let p = unsafe { System.realloc(ptr, layout, new_size) };
            if !p.is_null() {
                sub(layout.size());
                add(new_size);
            }
            p
        }
    }

    /// `f`'s result and the most bytes this thread held at once while it ran, above what it
    /// held before.
    #[cfg(feature = "service")]
    pub fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
        let base = NOW.with(Cell::get);
        PEAK.with(|p| p.set(base));
        let out = f();
        (out, PEAK.with(Cell::get) - base)
    }
}

#[global_allocator]
static ALLOCATOR: counting::Counting = counting::Counting;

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
        config.tags[0].max_range_m = 1.0;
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
        let det = match TagDetector::new(&config) {
            Ok(det) => det,
            Err(e) => {
                // A long chirp validates, unless its chirp interval puts the tag's Doppler
                // within a bin of the clutter line (few chirps, coarse bins).
                prop_assert!(cfg_samples < 200 || e.field == "tag.modulation_hz", "{e}");
                return Ok(());
            }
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

/// Tag frequencies around and on the clutter line (f_m·T_r an integer, or within a Doppler bin
/// or two of one): each is refused at validation or detects on a frame of noise without a
/// panic. 500 kHz with the paper's 520 µs (260 cycles) once validated with a warning and then
/// panicked on an empty search region.
#[test]
fn no_tag_frequency_that_validates_panics_the_detector() {
    let base = RadarConfig::paper();
    let (tr, n) = (base.chirp_interval_s, base.chirps_per_frame as f64);
    let shape = base.cube_shape().to_vec();
    let mut x = 7u64;
    let noise: Vec<f32> = (0..shape.iter().product::<usize>())
        .map(|_| {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((x >> 33) as f32 / (1u64 << 31) as f32 - 0.5) * 100.0
        })
        .collect();
    let mut built = 0;
    for k in [200.0, 260.0, 300.0] {
        for off in [0.0, 0.5 / n, 1.0 / n, 2.0 / n, 0.04, 0.05, 0.1, 0.25] {
            for sign in [1.0, -1.0] {
                let mut c = base.clone();
                c.tags[0].modulation_hz = (k + sign * off) / tr;
                let Ok(det) = TagDetector::new(&c) else {
                    assert!(off < 0.05, "{} Hz is usable", c.tags[0].modulation_hz);
                    continue;
                };
                built += 1;
                let array = NpyArray {
                    shape: shape.clone(),
                    data: NpyData::F32(noise.clone()),
                };
                let cube = Cube::from_npy(array, &c).unwrap();
                let _ = det.detect(&cube, &mut det.workspace()).unwrap();
            }
        }
    }
    assert!(built >= 18, "{built} usable frequencies");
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

/// PCD headers of arbitrary fields, sizes, counts, point counts and encodings over arbitrary
/// data, `.npy` headers of arbitrary shapes, and corrupted PointCloud2 messages, through the
/// service's one ingest entry: an error or a cloud, never a panic, and never more memory than a
/// fixed multiple of the body limit, whatever the headers claim (F2, F4).
#[cfg(feature = "service")]
mod ingest {
    use super::counting::peak_during;
    use caltag::session::ingest::{ScanFormat, ScanLimits, decode_scan};
    use proptest::prelude::*;

    const BODY_LIMIT: usize = 1 << 20;

    fn pcd(fields: &[(char, u8, u32)], points: u64, encoding: &str, tail: &[u8]) -> Vec<u8> {
        let names = ["x", "y", "z", "intensity", "ring", "t"];
        let mut h = String::from("# .PCD v0.7\nVERSION 0.7\nFIELDS");
        for k in 0..fields.len() {
            h.push(' ');
            h.push_str(names[k % names.len()]);
        }
        h.push_str("\nSIZE");
        for f in fields {
            h.push_str(&format!(" {}", f.1));
        }
        h.push_str("\nTYPE");
        for f in fields {
            h.push_str(&format!(" {}", f.0));
        }
        h.push_str("\nCOUNT");
        for f in fields {
            h.push_str(&format!(" {}", f.2));
        }
        h.push_str(&format!(
            "\nWIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {encoding}\n"
        ));
        let mut b = h.into_bytes();
        b.extend_from_slice(tail);
        b
    }

    fn check(bytes: &[u8], format: ScanFormat) -> Result<(), TestCaseError> {
        let limits = ScanLimits::for_body_limit(BODY_LIMIT);
        let (_, peak) =
            peak_during(|| decode_scan(bytes, format, limits).map(|(c, _)| c.points.len()));
        prop_assert!(
            peak <= 16 * BODY_LIMIT,
            "{} bytes of {format:?} made the decoder hold {peak} bytes",
            bytes.len()
        );
        Ok(())
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

        #[test]
        fn arbitrary_pcd_headers_and_data(
            fields in proptest::collection::vec(
                (prop_oneof![Just('F'), Just('U'), Just('I'), Just('X')], prop_oneof![Just(1u8), Just(2), Just(4), Just(8), any::<u8>()], prop_oneof![Just(1u32), 0u32..5000]),
                0..6,
            ),
            points in prop_oneof![0u64..100, any::<u32>().prop_map(u64::from), any::<u64>()],
            encoding in prop_oneof![Just("ascii"), Just("binary"), Just("binary_compressed"), Just("BINARY_COMPRESSED"), Just("x")],
            sizes in (any::<u32>(), any::<u32>()),
            tail in proptest::collection::vec(any::<u8>(), 0..2048),
        ) {
            let mut data = Vec::new();
            if encoding.eq_ignore_ascii_case("binary_compressed") {
                data.extend_from_slice(&sizes.0.to_le_bytes());
                data.extend_from_slice(&sizes.1.to_le_bytes());
            }
            data.extend_from_slice(&tail);
            check(&pcd(&fields, points, encoding, &data), ScanFormat::Pcd)?;
        }

        /// A binary_compressed header consistent with itself (the block's declared size is
        /// exactly what its fields and points need) over a short block: the expansion the
        /// header promises must not be allocated before it is checked against the limits.
        #[test]
        fn consistent_compressed_pcd_headers_claiming_large_expansions(
            extra in 1u32..5000,
            points in 1u64..87_000,
            csize in 0u32..4096,
            tail in proptest::collection::vec(any::<u8>(), 0..2048),
        ) {
            let fields = [('F', 4u8, 1u32), ('F', 4, 1), ('F', 4, 1), ('F', 4, extra)];
            let step: u64 = 12 + 4 * u64::from(extra);
            let mut data = csize.to_le_bytes().to_vec();
            data.extend_from_slice(&((step * points).min(u64::from(u32::MAX)) as u32).to_le_bytes());
            data.extend_from_slice(&tail);
            check(&pcd(&fields, points, "binary_compressed", &data), ScanFormat::Pcd)?;
        }

        #[test]
        fn arbitrary_npy_headers_and_data(
            dims in proptest::collection::vec(prop_oneof![0usize..10, any::<u32>().prop_map(|v| v as usize)], 0..4),
            descr in prop_oneof![Just("<f4"), Just("<f8"), Just(">f8"), Just("<c16"), Just("|u1")],
            tail in proptest::collection::vec(any::<u8>(), 0..2048),
        ) {
            let shape: Vec<String> = dims.iter().map(usize::to_string).collect();
            let mut b = super::header(descr, &format!("{},", shape.join(", ")));
            b.extend_from_slice(&tail);
            check(&b, ScanFormat::Npy)?;
        }

        #[test]
        fn corrupted_pointcloud2_messages(
            n in 0usize..40,
            big in any::<bool>(),
            edits in proptest::collection::vec((any::<usize>(), any::<u8>()), 1..8),
        ) {
            let mut bytes = caltag::formats::cdr::encode_pointcloud2(&super::sample_cloud_message(n, 16), big);
            let len = bytes.len();
            for (at, v) in edits {
                bytes[at % len] = v;
            }
            check(&bytes, ScanFormat::PointCloud2Cdr)?;
        }

        #[test]
        fn arbitrary_bytes_in_every_format(bytes in proptest::collection::vec(any::<u8>(), 0..1024)) {
            for format in [ScanFormat::Npy, ScanFormat::Pcd, ScanFormat::PointCloud2Cdr, ScanFormat::sniff(&bytes)] {
                check(&bytes, format)?;
            }
        }
    }
}
