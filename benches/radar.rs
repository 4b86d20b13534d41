//! Tag pipeline per stage on a paper-size frame (8 × 128 × 992, int16), and the
//! corner-reflector baseline for comparison. Run: `cargo bench --bench radar`.

use caltag::radar::TagDetector;
use caltag::radar::corner::{CornerDetector, CornerWindow};
use caltag::sim::radar::cube_from_frame;
use caltag::sim::{RadarSim, Scene, SceneKind, Target};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn radar(c: &mut Criterion) {
    let sim = RadarSim::paper();
    let frame = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0)),
        1,
    );
    let cube = cube_from_frame(&frame);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut g = c.benchmark_group("tag");
    g.bench_function("range_doppler", |b| {
        b.iter(|| det.range_doppler(black_box(&cube), &mut ws))
    });
    det.range_doppler(&cube, &mut ws);
    g.bench_function("search_and_music", |b| {
        b.iter(|| det.search_and_refine(black_box(&cube), &mut ws).unwrap())
    });
    g.bench_function("whole", |b| {
        b.iter(|| det.detect(black_box(&cube), &mut ws).unwrap())
    });
    g.finish();

    let frame = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::corner(7.0, -1.0)),
        1,
    );
    let cube = cube_from_frame(&frame);
    let corner = CornerDetector::new(&sim.config).unwrap();
    let mut g = c.benchmark_group("corner");
    for (name, rw, aw) in [
        ("window_10deg_20cm", 0.2, 10f64),
        ("window_60deg_2m", 2.0, 60f64),
    ] {
        let w = CornerWindow {
            range_m: frame.truth.range_m.unwrap(),
            azimuth_rad: frame.truth.azimuth_rad.unwrap(),
            range_width_m: rw,
            azimuth_width_rad: aw.to_radians(),
        };
        g.bench_function(name, |b| {
            b.iter(|| corner.detect(black_box(&cube), &w).unwrap())
        });
    }
    g.finish();

    c.bench_function("simulate_cluttered_frame", |b| {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0));
        b.iter(|| sim.simulate(black_box(&scene), 3))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = radar
}
criterion_main!(benches);
