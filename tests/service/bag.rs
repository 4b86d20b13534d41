//! A station run recorded as a vehicle records it, and its MCAP written with the `mcap` crate:
//! shared by the recording tests and the recording bench.

use crate::common;
use caltag::formats::{cdr, npy};
use caltag::lidar::PointCloud;
use caltag::sim::lidar::LidarSim;
use caltag::sim::{Pose2, RadarSim, Scene, SceneKind, Target};
use std::path::{Path, PathBuf};

pub const RADAR_TOPIC: &str = "/radar/adc_cube";
pub const LIDAR_TOPIC: &str = "/lidar/points";

pub struct Recorded {
    pub pose: Pose2,
    pub dir: PathBuf,
    /// (kind, t_ns, file) in recording order.
    pub messages: Vec<(&'static str, u64, PathBuf)>,
}

/// A station run as a vehicle records it: the tag held still at 9 places in the cluttered
/// hall for 1.5 s each (4 radar frames every 0.5 s, `scans_per_place` LiDAR scans every 0.25 s), carried for 3 s
/// between places. A place whose first scan alone shows too little of the board still pairs:
/// the dwell's later scans find it, and the overlap with the radar's frames stays over the
/// 1 s `pairing.dwell_s`.
pub fn station_run(tag: &str, scans_per_place: u64) -> Recorded {
    station_run_with(tag, scans_per_place, RadarSim::paper())
}

/// [`station_run`] with another radar (complex sampling, say); its pose is the run's.
pub fn station_run_with(tag: &str, scans_per_place: u64, mut rsim: RadarSim) -> Recorded {
    let dir = std::env::temp_dir().join(format!("caltag-bag-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let pose = Pose2::new(0.1, -0.06, 3f64.to_radians());
    rsim.pose = pose;
    let lsim = LidarSim::default();
    let mut messages = Vec::new();
    let t0: u64 = 1_765_000_000_000_000_000;
    for (k, p) in common::places(pose).into_iter().enumerate() {
        let scene =
            Scene::preset(SceneKind::Cluttered, Target::tag(p[0], p[1])).facing([pose.x, pose.y]);
        let start = t0 + k as u64 * 4_500_000_000;
        let mut events: Vec<(&'static str, u64, PathBuf)> = Vec::new();
        for f in 0..4u64 {
            let file = dir.join(format!("r{k}_{f}.npy"));
            let frame = rsim.simulate(&scene, 100 * k as u64 + f);
            std::fs::write(&file, npy::write(&frame.to_npy())).unwrap();
            events.push(("radar", start + f * 500_000_000, file));
        }
        for j in 0..scans_per_place {
            let file = dir.join(format!("l{k}_{j}.npy"));
            let scan = lsim.simulate(&scene, 1000 * k as u64 + j);
            let cloud = PointCloud::new(scan.cloud.points.clone(), None).unwrap();
            std::fs::write(&file, npy::write(&cloud.to_npy())).unwrap();
            events.push(("lidar", start + j * 250_000_000, file));
        }
        events.sort_by_key(|e| e.1);
        messages.extend(events);
    }
    Recorded {
        pose,
        dir,
        messages,
    }
}

/// The run written from Rust: the `mcap` crate's writer (chunks compressed as asked), our CDR
/// encoders (the messages rosbags would serialise).
pub fn write_mcap_from_rust(r: &Recorded, out: &Path, compression: Option<mcap::Compression>) {
    let file = std::io::BufWriter::new(std::fs::File::create(out).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(compression)
        .profile("ros2")
        .create(file)
        .unwrap();
    let empty = Default::default();
    let rs = w
        .add_schema("std_msgs/msg/Int16MultiArray", "ros2msg", b"")
        .unwrap();
    let ls = w
        .add_schema("sensor_msgs/msg/PointCloud2", "ros2msg", b"")
        .unwrap();
    let rc = w.add_channel(rs, RADAR_TOPIC, "cdr", &empty).unwrap();
    let lc = w.add_channel(ls, LIDAR_TOPIC, "cdr", &empty).unwrap();
    for (seq, (kind, t, file)) in r.messages.iter().enumerate() {
        let a = npy::read(&std::fs::read(file).unwrap()).unwrap();
        let (channel, data) = if *kind == "radar" {
            let npy::NpyData::I16(v) = &a.data else {
                panic!("int16 frames")
            };
            let dims = [
                ("antennas", a.shape[0] as u32),
                ("chirps", a.shape[1] as u32),
                ("samples", a.shape[2] as u32),
            ];
            (rc, cdr::encode_int16_multiarray(&dims, v))
        } else {
            let cloud = PointCloud::from_npy(a).unwrap();
            let mut msg = cdr::cloud_message(&cloud.points, None, 16, false);
            msg.stamp_sec = (t / 1_000_000_000) as i32;
            msg.stamp_nanosec = (t % 1_000_000_000) as u32;
            (lc, cdr::encode_pointcloud2(&msg, false))
        };
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: seq as u32,
            log_time: *t,
            publish_time: *t,
        };
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
}
