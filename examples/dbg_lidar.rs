use caltag::lidar::{LidarConfig, PointCloud, detect};
use caltag::sim::lidar::{Head, LidarSim, Surface};
use caltag::sim::scenes::Mount;
use caltag::sim::{Scene, SceneKind, Target};
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let (x, y, h, lh, head, kind) = (a[0], a[1], a[2], a[3], a[4] as usize, a[5] as usize);
    let head = [Head::vlp16(), Head::os1(32), Head::os1(64), Head::os1(128)][head].clone();
    let kind = [SceneKind::Open, SceneKind::Indoor, SceneKind::Cluttered][kind];
    let roof = lh >= 1.5;
    let sim = if roof { LidarSim::roof(head, lh) } else { LidarSim { head, height_m: lh, ..LidarSim::default() } };
    let radar = if roof { [2.0, -0.3] } else { [0.1, -0.3] };
    let scene = if a.len() > 6 { Scene::preset(kind, Target::tag(x, y)) } else { Scene::station(kind, Target::tag(x, y), h, &[[0.0, 0.0], radar], 1)
        .with_mount(Mount::Tripod { leg_phase_rad: 0.3 }).facing(radar) };
    let scans: Vec<_> = (0..10).map(|k| sim.simulate(&scene, 100 + k)).collect();
    let t = scans[0].target_xyz.unwrap();
    println!("truth {t:?} beams {}", scans[0].target_beams);
    for s in &scans[..0] {
        for (p, su) in s.cloud.points.iter().zip(&s.surfaces) {
            if *su == Surface::Target || *su == Surface::Mount {
                println!("  {su:?} {:.3} {:.3} {:.3} el {:.3}", p[0], p[1], p[2], p[2].atan2(p[0].hypot(p[1])).to_degrees());
            }
        }
    }
    let cloud = PointCloud::merge(&scans.iter().map(|s| s.cloud.clone()).collect::<Vec<_>>());
    let (out, tr) = caltag::lidar::fiducial::detect_explained(&cloud, &LidarConfig::default(), Some([t[0], t[1]]));
    for l in tr { if !l.contains("21.9") { println!("{l}"); } }
    println!("{out:?}");
}
