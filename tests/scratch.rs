use caltag::radar::{TagDetector, TagOutcome};
use caltag::sim::{Noise, OutputDtype, RadarSim, Scene, SceneKind, Target, radar::cube_from_frame};

#[test]
fn scratch() {
    let mut sim = RadarSim::paper();
    sim.noise = Noise::None;
    sim.output = OutputDtype::Float64;
    let det = TagDetector::new(&sim.config).unwrap();
    let mut ws = det.workspace();
    for (x, y) in [
        (1.0, 0.0),
        (5.0, 2.0),
        (10.0, -5.0),
        (7.0, 10.0),
        (14.0, 3.0),
        (0.6, 0.8),
    ] {
        let scene = Scene::preset(SceneKind::Cluttered, Target::tag(x, y));
        let t0 = std::time::Instant::now();
        let f = sim.simulate(&scene, 1);
        let t1 = t0.elapsed();
        let cube = cube_from_frame(&f);
        let t0 = std::time::Instant::now();
        let out = det.detect(&cube, &mut ws).unwrap();
        let t2 = t0.elapsed();
        let tr = f.truth.range_m.unwrap();
        let ta = f.truth.azimuth_rad.unwrap();
        match out {
            TagOutcome::Found(d) => println!(
                "({x},{y}) r {tr:.4} err {:.3} mm az {:.3} err {:.4} deg dop {:.1} fm {:.1} snr {:.1} pcr {:.1} {:?} sim {t1:?} det {t2:?}",
                (d.range_m - tr) * 1e3,
                ta.to_degrees(),
                (d.azimuth_rad - ta).to_degrees(),
                d.doppler_hz,
                d.modulation_hz,
                d.snr_db,
                d.peak_to_clutter_db,
                d.quality.verdict
            ),
            TagOutcome::NotFound(n) => println!("({x},{y}) not found {n}"),
        }
    }
}
