//! Tag pipeline per stage on a paper-size frame (8 × 128 × 992, int16), the hardware floor
//! (one FFT of every chirp) beside it, and the corner-reflector baseline for comparison.
//! Run: `cargo bench --bench radar`. After criterion's groups it prints one JSON line with
//! the whole pipeline's and the floor's medians from interleaved runs and their ratio.

use caltag::radar::TagDetector;
use caltag::radar::corner::{CornerDetector, CornerWindow};
use caltag::radar::spectrum::FloorFft;
use caltag::sim::radar::cube_from_frame;
use caltag::sim::{RadarSim, Scene, SceneKind, Target};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;
use std::time::Instant;

fn tag_frame(sim: &RadarSim) -> caltag::radar::Cube {
    let frame = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0)),
        1,
    );
    cube_from_frame(&frame)
}

fn radar(c: &mut Criterion) {
    let sim = RadarSim::paper();
    let cube = tag_frame(&sim);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut floor = FloorFft::new(&sim.config);
    let mut g = c.benchmark_group("tag");
    g.bench_function("floor_one_fft_per_chirp", |b| {
        b.iter(|| floor.run(black_box(&cube)))
    });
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

/// The ratio the issue asks for, measured so that drift in the machine's load hits both
/// sides alike: whole and floor alternate, one frame each, and the medians are compared.
fn ratio(_: &mut Criterion) {
    let sim = RadarSim::paper();
    let cube = tag_frame(&sim);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut floor = FloorFft::new(&sim.config);
    let (mut whole_ms, mut floor_ms) = (Vec::new(), Vec::new());
    for i in 0..2000 {
        let t = Instant::now();
        black_box(det.detect(black_box(&cube), &mut ws).unwrap());
        let w = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        black_box(floor.run(black_box(&cube)));
        let f = t.elapsed().as_secs_f64() * 1e3;
        if i >= 100 {
            whole_ms.push(w);
            floor_ms.push(f);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (w, f) = (median(&mut whole_ms), median(&mut floor_ms));
    println!(
        "{}",
        serde_json::json!({
            "interleaved_runs": whole_ms.len(),
            "whole_median_ms": w,
            "floor_median_ms": f,
            "whole_over_floor": w / f,
        })
    );
}

/// Frames per second with 1, 2, … threads (up to the cores there are), each thread with its
/// own detector workspace and its own copy of the frame, as independent frames are processed.
fn throughput(_: &mut Criterion) {
    let sim = RadarSim::paper();
    let cube = tag_frame(&sim);
    let det = TagDetector::new(&sim.config).unwrap();
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut rates = Vec::new();
    for threads in 1..=cores {
        let seconds = 5.0;
        let counts: Vec<u64> = std::thread::scope(|s| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    let (det, cube) = (&det, cube.clone());
                    s.spawn(move || {
                        let mut ws = det.workspace();
                        let t = Instant::now();
                        let mut n = 0u64;
                        while t.elapsed().as_secs_f64() < seconds {
                            black_box(det.detect(black_box(&cube), &mut ws).unwrap());
                            n += 1;
                        }
                        n
                    })
                })
                .collect();
            workers.into_iter().map(|w| w.join().unwrap()).collect()
        });
        rates.push(counts.iter().sum::<u64>() as f64 / seconds);
    }
    println!(
        "{}",
        serde_json::json!({
            "frames_per_s_by_threads": rates,
            "scaling_vs_one_thread": rates.iter().map(|r| r / rates[0]).collect::<Vec<_>>(),
        })
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30);
    targets = radar, ratio, throughput
}
criterion_main!(benches);
