//! Files written by other tools (`tests/fixtures/make_fixtures.py`: numpy, pypcd4, open3d,
//! rosbags), read by ours. Our own writers and simulator agree with our readers and detector by
//! construction; these do not: a textbook FMCW frame with its own constants and geometry, a
//! ray-cast LiDAR scan, and each format from its own library.

use caltag::formats::npy::{self, NpyData};
use caltag::lidar::PointCloud;
use caltag::lidar::fiducial::{LidarConfig, LidarOutcome, detect};
use caltag::radar::{Cube, RadarConfig, TagDetector, TagOutcome};
use std::path::PathBuf;

fn path(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(rel)
}

fn bytes(rel: &str) -> Vec<u8> {
    std::fs::read(path(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn json(rel: &str) -> serde_json::Value {
    serde_json::from_slice(&bytes(rel)).unwrap()
}

fn f64s(rel: &str) -> Vec<f64> {
    match npy::read(&bytes(rel)).unwrap().data {
        NpyData::F32(v) => v.into_iter().map(f64::from).collect(),
        NpyData::F64(v) => v,
        NpyData::I16(v) => v.into_iter().map(f64::from).collect(),
        other => panic!("{rel}: unexpected dtype {}", other.dtype_name()),
    }
}

/// Rows of `width` values of a numpy array saved beside a fixture.
fn rows(rel: &str, width: usize) -> Vec<Vec<f64>> {
    f64s(rel).chunks(width).map(<[f64]>::to_vec).collect()
}

#[test]
fn a_textbook_fmcw_frame_gives_the_hand_worked_range_and_azimuth() {
    let config =
        RadarConfig::from_json(&std::fs::read_to_string(path("radar_fmcw/radar.json")).unwrap())
            .unwrap();
    let truth = json("radar_fmcw/truth.json");
    let cube = Cube::from_npy(npy::read(&bytes("radar_fmcw/frame.npy")).unwrap(), &config).unwrap();
    let det = TagDetector::new(&config).unwrap();
    let d = match det.detect(&cube, &mut det.workspace()).unwrap() {
        TagOutcome::Found(d) => d,
        TagOutcome::NotFound(n) => panic!("tag not found in the textbook frame: {n}"),
    };
    let f = |k: &str| truth[k].as_f64().unwrap();
    let (er, ea) = (d.range_m - f("range_m"), d.azimuth_rad - f("azimuth_rad"));
    println!(
        "textbook frame: range error {:.3} mm (CRB {:.3} mm), azimuth error {:.4}° (CRB {:.4}°), doppler {:.1} Hz",
        er * 1e3,
        f("crb_range_m") * 1e3,
        ea.to_degrees(),
        f("crb_azimuth_rad").to_degrees(),
        d.doppler_hz
    );
    // One frame: 4σ of an efficient estimator (1 in 16 000), σ the script's Cramér–Rao bound.
    assert!(er.abs() <= 4.0 * f("crb_range_m"), "range error {er} m");
    assert!(
        ea.abs() <= 4.0 * f("crb_azimuth_rad"),
        "azimuth error {ea} rad"
    );
    // The Doppler lane is f_m·T_r's fraction over T_r, within one Doppler bin of the frame.
    let bin = 1.0 / (config.chirps_per_frame as f64 * config.chirp_interval_s);
    assert!(
        (d.doppler_hz - f("doppler_hz")).abs() < bin,
        "{}",
        d.doppler_hz
    );
}

fn cloud(rel: &str) -> PointCloud {
    PointCloud::from_pcd(&bytes(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn assert_points(rel: &str, got: &PointCloud, want: &[Vec<f64>], tol: f64) {
    assert_eq!(got.points.len(), want.len(), "{rel}: point count");
    for (k, (p, w)) in got.points.iter().zip(want).enumerate() {
        for c in 0..3 {
            assert!(
                (p[c] - w[c]).abs() <= tol,
                "{rel}: point {k} axis {c}: {} vs {}",
                p[c],
                w[c]
            );
        }
    }
}

#[test]
fn pcd_files_from_pypcd4_in_every_encoding_read_exactly() {
    let want = rows("pcd/small_cloud.npy", 4);
    for enc in ["ascii", "binary", "binary_compressed"] {
        let rel = format!("pcd/pypcd4_{enc}.pcd");
        let c = cloud(&rel);
        // float32 on both sides (ascii prints the shortest round-trip form): exact.
        assert_points(&rel, &c, &want, 0.0);
        let i = c
            .intensity
            .as_ref()
            .unwrap_or_else(|| panic!("{rel}: no intensity"));
        assert!(
            i.iter().zip(&want).all(|(a, w)| *a == w[3]),
            "{rel}: intensity"
        );
    }
}

#[test]
fn pcd_files_from_open3d_in_every_encoding_read() {
    let want = rows("pcd/small_cloud.npy", 4);
    for enc in ["ascii", "binary", "binary_compressed"] {
        let rel = format!("pcd/open3d_{enc}.pcd");
        let c = cloud(&rel);
        // open3d stores float64 coordinates from the float32 values, ascii in 6+ digits.
        assert_points(&rel, &c, &want, 1e-6);
    }
}

#[test]
fn an_organised_pcd_with_nan_returns_drops_exactly_the_nan_points() {
    let all = rows("pcd/organised_nan.npy", 4);
    let finite: Vec<Vec<f64>> = all.iter().filter(|r| r[0].is_finite()).cloned().collect();
    let c = cloud("pcd/pypcd4_organised_nan.pcd");
    assert_eq!(c.dropped_non_finite, all.len() - finite.len());
    assert_points("pcd/pypcd4_organised_nan.pcd", &c, &finite, 0.0);
}

#[test]
fn integer_coordinates_in_a_pcd_read_as_their_values() {
    let want = rows("pcd/int16_xyz.npy", 3);
    assert_points(
        "pcd/pypcd4_int16_xyz.pcd",
        &cloud("pcd/pypcd4_int16_xyz.pcd"),
        &want,
        0.0,
    );
}

#[test]
fn a_padded_pointcloud2_serialised_by_rosbags_reads_exactly() {
    let want = rows("ros2/pointcloud2_padded.npy", 4);
    let c = PointCloud::from_pointcloud2(&bytes("ros2/pointcloud2_padded.cdr")).unwrap();
    assert_points("ros2/pointcloud2_padded.cdr", &c, &want, 0.0);
    let i = c.intensity.unwrap();
    assert!(i.iter().zip(&want).all(|(a, w)| *a == w[3]));
}

#[test]
fn npy_files_from_numpy_in_fortran_order_and_big_endian_read_as_c_order_values() {
    // a[i, j, k] = 100 i + 10 j + k over shape (2, 3, 4), written in C order here.
    let expect: Vec<f64> = (0..2)
        .flat_map(|i| (0..3).flat_map(move |j| (0..4).map(move |k| (100 * i + 10 * j + k) as f64)))
        .collect();
    for rel in [
        "npy/fortran_f8.npy",
        "npy/big_endian_i2.npy",
        "npy/big_endian_f4.npy",
    ] {
        let a = npy::read(&bytes(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"));
        assert_eq!(a.shape, vec![2, 3, 4], "{rel}");
        assert_eq!(f64s(rel), expect, "{rel}");
    }
    let a = npy::read(&bytes("npy/big_endian_fortran_c8.npy")).unwrap();
    assert_eq!(a.shape, vec![2, 3, 4]);
    let NpyData::C64(v) = a.data else {
        panic!("complex64 expected")
    };
    for (z, e) in v.iter().zip(&expect) {
        assert_eq!((f64::from(z.re), f64::from(z.im)), (*e, e / 2.0));
    }
}

#[test]
fn a_ray_cast_scan_of_a_board_on_a_tripod_pole_finds_the_board_with_defaults() {
    let truth = json("pcd/pypcd4_tripod_board.json");
    let c = cloud("pcd/pypcd4_tripod_board.pcd");
    assert_eq!(c.points.len() as u64, truth["points"].as_u64().unwrap());
    let d = match detect(&c, &LidarConfig::default()) {
        LidarOutcome::Found(d) => d,
        LidarOutcome::NotFound(n) => panic!("board not found: {n:?}"),
    };
    let centre: Vec<f64> = truth["board_centre_m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let f = |k: &str| truth[k].as_f64().unwrap();
    let (dx, dy, dz) = (d.x_m - centre[0], d.y_m - centre[1], d.z_m - centre[2]);
    let r = centre[0].hypot(centre[1]);
    let (across, along) = (
        (-dx * centre[1] + dy * centre[0]) / r,
        (dx * centre[0] + dy * centre[1]) / r,
    );
    println!(
        "tripod board: across {:.1} mm, along {:.1} mm, z {:.1} mm ({} points, {} rings)",
        across * 1e3,
        along * 1e3,
        dz * 1e3,
        d.points,
        d.rings
    );
    // The centroid of a regular angular grid over the face lies within half a column (across)
    // and half a ring spacing (up) of its centre; the range noise averages over the returns.
    let noise = 3.0 * f("range_noise_m") / (d.points as f64).sqrt();
    assert!(
        across.abs() <= f("column_spacing_m") / 2.0 + noise,
        "across {across}"
    );
    assert!(along.abs() <= noise + 1e-3, "along {along}");
    assert!(dz.abs() <= f("ring_spacing_m") / 2.0 + noise, "z {dz}");
}
