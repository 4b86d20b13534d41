//! LiDAR fiducial detection on a roof-mounted 128-beam head (131 072 points a scan) in the
//! cluttered station hall: one scan and a ten-scan dwell, one thread. Run:
//! `cargo bench --bench lidar`.

use caltag::experiment::Geometry;
use caltag::lidar::{LidarConfig, PointCloud, detect};
use caltag::sim::lidar::{Head, LidarSim};
use caltag::sim::{SceneKind, Target};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn scans(n: u64) -> Vec<PointCloud> {
    let sim = LidarSim {
        dropout: 0.0,
        ..LidarSim::roof(Head::os1(128), caltag::experiment::STATION_LIDAR_HEIGHT_M)
    };
    let station = Geometry::Station;
    let radar = station.radar_pose(0.0);
    let scene = station.scene(SceneKind::Cluttered, Target::tag(7.0, -1.0), &radar, 1);
    (0..n).map(|k| sim.simulate(&scene, k).cloud).collect()
}

fn lidar(c: &mut Criterion) {
    let cfg = LidarConfig::default();
    let all = scans(10);
    let one = all[0].clone();
    // Under the hall's ceiling nearly every beam returns; the count is printed with the figures.
    println!("one scan: {} points", one.points.len());
    let dwell = PointCloud::merge(&all);
    println!("dwell: {} points", dwell.points.len());
    let mut g = c.benchmark_group("lidar");
    g.sample_size(20);
    g.bench_function("one_scan_128_beams", |b| {
        b.iter(|| detect(black_box(&one), &cfg))
    });
    g.bench_function("dwell_10_scans_128_beams", |b| {
        b.iter(|| detect(black_box(&dwell), &cfg))
    });
    g.finish();
}

criterion_group!(benches, lidar);
criterion_main!(benches);
