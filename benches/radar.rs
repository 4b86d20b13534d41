//! Tag pipeline per stage on a paper-size frame (8 × 128 × 992, int16), the hardware floor
//! (one FFT of every chirp) beside it, and the corner-reflector baseline for comparison.
//! Run: `cargo bench --bench radar`. After criterion's groups it prints one JSON line with
//! the whole pipeline's and the floor's medians from interleaved runs and their ratio, and one
//! with three tags' frame (500.2, 620.3 and 380.1 kHz, found in one pass) against one tag's.

use caltag::radar::config::TagConfig;
use caltag::radar::corner::{CornerDetector, CornerWindow};
use caltag::radar::spectrum::FloorFft;
use caltag::radar::{TagDetector, TagOutcome};
use caltag::sim::radar::cube_from_frame;
use caltag::sim::{RadarSim, Scene, SceneKind, SceneTag, Target};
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
        b.iter(|| det.search_and_refine(black_box(&cube), &mut ws, 0).unwrap())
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

/// A frame without the tag (the corner scene's), searched with a still tag's config and with a
/// walked one's (`max_radial_speed_mps` 1.5): the walked search also looks for the lower
/// harmonic alone (the upper may hide in the clutter notch) before it gives up. Prints the
/// interleaved medians and their ratio.
fn no_tag(c: &mut Criterion) {
    let sim = RadarSim::paper();
    let frame = sim.simulate(
        &Scene::preset(SceneKind::Cluttered, Target::corner(7.0, -1.0)),
        1,
    );
    let cube = cube_from_frame(&frame);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut walked = sim.config.clone();
    walked.processing.max_radial_speed_mps = 1.5;
    let walked = TagDetector::new(&walked).unwrap();
    let mut walked_ws = walked.workspace();
    let mut g = c.benchmark_group("no_tag");
    g.bench_function("still", |b| {
        b.iter(|| det.detect(black_box(&cube), &mut ws).unwrap())
    });
    g.bench_function("walked", |b| {
        b.iter(|| walked.detect(black_box(&cube), &mut walked_ws).unwrap())
    });
    g.finish();
    let (runs, s, w) = interleaved_medians(
        2000,
        || {
            black_box(det.detect(black_box(&cube), &mut ws).unwrap());
        },
        || {
            black_box(walked.detect(black_box(&cube), &mut walked_ws).unwrap());
        },
    );
    println!(
        "{}",
        serde_json::json!({
            "interleaved_runs": runs,
            "no_tag_still_median_ms": s,
            "no_tag_walked_median_ms": w,
            "walked_over_still": w / s,
        })
    );
}

/// The ratio the issue asks for, measured so that drift in the machine's load hits both
/// sides alike: whole and floor alternate, one frame each, and the medians are compared.
fn ratio(_: &mut Criterion) {
    let sim = RadarSim::paper();
    let cube = tag_frame(&sim);
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    let mut floor = FloorFft::new(&sim.config);
    let (runs, w, f) = interleaved_medians(
        2000,
        || {
            black_box(det.detect(black_box(&cube), &mut ws).unwrap());
        },
        || {
            black_box(floor.run(black_box(&cube)));
        },
    );
    println!(
        "{}",
        serde_json::json!({
            "interleaved_runs": runs,
            "whole_median_ms": w,
            "floor_median_ms": f,
            "whole_over_floor": w / f,
        })
    );
}

/// Runs `a` and `b` alternately `n` times; the medians (ms) after the first 100 of each, so that
/// drift in the machine's load hits both alike.
fn interleaved_medians(n: usize, mut a: impl FnMut(), mut b: impl FnMut()) -> (usize, f64, f64) {
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    for i in 0..n {
        let t = Instant::now();
        a();
        let x = t.elapsed().as_secs_f64() * 1e3;
        let t = Instant::now();
        b();
        let y = t.elapsed().as_secs_f64() * 1e3;
        if i >= 100 {
            ta.push(x);
            tb.push(y);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (ta.len(), median(&mut ta), median(&mut tb))
}

/// The three tags (500.2, 620.3 and 380.1 kHz) in one cluttered frame.
fn three_tag_setup() -> (
    TagDetector,
    caltag::radar::Cube,
    TagDetector,
    caltag::radar::Cube,
) {
    let one = RadarSim::paper();
    let mut three = RadarSim::paper();
    let t = one.config.tag().clone();
    three.config.tags = [500.2e3, 620.3e3, 380.1e3]
        .map(|f| TagConfig {
            modulation_hz: f,
            ..t.clone()
        })
        .to_vec();
    let scene = Scene::preset(SceneKind::Cluttered, Target::tag(7.0, -1.0)).with_more_tags(vec![
        SceneTag::new(4.5, 1.5, 620.3e3),
        SceneTag::new(11.0, 2.5, 380.1e3),
    ]);
    let cube3 = cube_from_frame(&three.simulate(&scene, 1));
    (
        TagDetector::new(&one.config).unwrap(),
        tag_frame(&one),
        TagDetector::new(&three.config).unwrap(),
        cube3,
    )
}

fn three_tags(c: &mut Criterion) {
    let (det1, cube1, det3, cube3) = three_tag_setup();
    let (mut ws1, mut ws3) = (det1.workspace(), det3.workspace());
    assert!(
        det3.detect_all(&cube3, &mut ws3)
            .unwrap()
            .iter()
            .all(|o| matches!(o, TagOutcome::Found(_)))
    );
    let mut g = c.benchmark_group("tags");
    g.bench_function("one_tag", |b| {
        b.iter(|| det1.detect_all(black_box(&cube1), &mut ws1).unwrap())
    });
    g.bench_function("three_tags", |b| {
        b.iter(|| det3.detect_all(black_box(&cube3), &mut ws3).unwrap())
    });
    g.finish();
    let (runs, a, b) = interleaved_medians(
        1100,
        || {
            black_box(det1.detect_all(black_box(&cube1), &mut ws1).unwrap());
        },
        || {
            black_box(det3.detect_all(black_box(&cube3), &mut ws3).unwrap());
        },
    );
    println!(
        "{}",
        serde_json::json!({
            "interleaved_runs": runs,
            "one_tag_median_ms": a,
            "three_tags_median_ms": b,
            "three_over_one": b / a,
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
    targets = radar, ratio, no_tag, three_tags, throughput
}
criterion_main!(benches);
