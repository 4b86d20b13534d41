//! A station calibrated with several tags at once: three tags with their own modulation
//! frequencies (and crystals off by tens of ppm) carried to three placements give nine
//! correspondences. The scene is the vehicle station's (roof LiDAR, bumper radar, tripods, the
//! hall's distractors), laid out once for all nine places so that only the tags move.

use crate::calib::Extrinsic;
use crate::experiment::{Geometry, STATION_RADAR_HEIGHT_M};
use crate::radar::config::TagConfig;
use crate::sim::{RadarSim, Scene, SceneKind, SceneTag, Target};
use rand::{Rng, SeedableRng};

/// The tags' modulation frequencies (Hz): far apart in f_m·T_r, so their Doppler lanes and
/// range regions do not meet on the paper's radar.
pub const TAGS_HZ: [f64; 3] = [500.2e3, 620.3e3, 380.1e3];

/// Each tag's crystal offset (ppm).
pub const TAGS_PPM: [f64; 3] = [0.0, 35.0, -60.0];

/// Where tag `t` stands at placement `p`, in the radar frame (range, azimuth in degrees): a
/// Latin square over near/mid/far × right/centre/left, so each placement is a triangle and the
/// nine places cover the field of view.
pub fn nominal(p: usize, t: usize) -> (f64, f64) {
    ([3.0, 7.0, 11.5][t], [-30.0, 0.0, 30.0][(t + p) % 3])
}

pub struct Station {
    /// The radar, its config holding the three tags, at the station's pose.
    pub sim: RadarSim,
    /// The true extrinsic (the radar's pose in the LiDAR frame).
    pub truth: Extrinsic,
    pub kind: SceneKind,
    /// places[p][t] in the scene (LiDAR) frame.
    pub places: Vec<Vec<[f64; 2]>>,
}

impl Station {
    /// The station with each place drawn near its nominal one (seeded), where the hall leaves
    /// room for a tripod and both sensors see it.
    pub fn new(kind: SceneKind, seed: u64) -> Station {
        let geometry = Geometry::Station;
        let mut sim = RadarSim::paper();
        sim.pose = geometry.radar_pose(0.04);
        let t = sim.config.tag().clone();
        sim.config.tags = TAGS_HZ
            .map(|f| TagConfig {
                modulation_hz: f,
                ..t.clone()
            })
            .to_vec();
        let truth = Extrinsic {
            x_m: sim.pose.x,
            y_m: sim.pose.y,
            yaw_rad: sim.pose.yaw,
        };
        let empty = geometry.scene(kind, Target::None, &sim.pose, seed);
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let places = (0..3)
            .map(|p| {
                (0..3)
                    .map(|t| {
                        let (r, a) = nominal(p, t);
                        // Widening by a step every 1000 tries where clutter fills the spot.
                        (0..4000)
                            .map(|i| {
                                let w = 1.0 + (i / 1000) as f64 * 0.5;
                                let rr = r + w * rng.random_range(-1.0..1.0);
                                let aa = (a + w * rng.random_range(-10.0..10.0f64)).to_radians();
                                sim.pose.to_scene([rr * aa.cos(), rr * aa.sin()])
                            })
                            .find(|&q| {
                                empty.is_clear(q, 0.6)
                                    && empty.has_clear_view([0.0, 0.0], q, 0.2)
                                    && empty.has_clear_view([sim.pose.x, sim.pose.y], q, 0.2)
                            })
                            .unwrap_or_else(|| {
                                let (r, a) = (r, a.to_radians());
                                sim.pose.to_scene([r * a.cos(), r * a.sin()])
                            })
                    })
                    .collect()
            })
            .collect();
        Station {
            sim,
            truth,
            kind,
            places,
        }
    }

    /// Placement `p`: the three tags standing at their places, the distractors clear of all
    /// nine places and the sight lines to them.
    pub fn scene(&self, p: usize, seed: u64) -> Scene {
        let all: Vec<[f64; 2]> = self.places.iter().flatten().copied().collect();
        let facing = [self.sim.pose.x, self.sim.pose.y];
        let mut s = Scene::station_for(
            self.kind,
            &all,
            STATION_RADAR_HEIGHT_M,
            &[[0.0, 0.0], facing],
            seed,
        )
        .facing(facing);
        let q = &self.places[p];
        s.target = Target::tag(q[0][0], q[0][1]);
        s.with_more_tags(
            (1..3)
                .map(|t| SceneTag {
                    oscillator_ppm: TAGS_PPM[t],
                    ..SceneTag::new(q[t][0], q[t][1], TAGS_HZ[t])
                })
                .collect(),
        )
    }
}

/// The tolerance the station's distance match uses (m): radar ≲ 1 cm, LiDAR board centroid
/// ≲ 2 cm, so 3σ of a distance difference stays below 0.1 m while the layout's distances
/// differ by metres.
pub const ASSOCIATION_TOLERANCE_M: f64 = 0.1;

impl Station {
    /// Placement `p`'s pairs as a station takes them: one radar frame (every tag in one pass),
    /// a 5-scan LiDAR dwell's boards, the boards told apart by the tags' distances. An error
    /// says which step failed.
    pub fn placement_pairs(&self, p: usize, seed: u64) -> Result<Vec<crate::calib::Pair>, String> {
        use crate::radar::{TagDetector, TagOutcome};
        let scene = self.scene(p, seed);
        let det = TagDetector::new(&self.sim.config).map_err(|e| e.to_string())?;
        let frame = self.sim.simulate(&scene, seed);
        let radar: Vec<[f64; 2]> = det
            .detect_all(
                &crate::sim::radar::cube_from_frame(&frame),
                &mut det.workspace(),
            )
            .map_err(|e| e.to_string())?
            .into_iter()
            .enumerate()
            .map(|(t, o)| match o {
                TagOutcome::Found(d) => Ok([d.x_m, d.y_m]),
                TagOutcome::NotFound(n) => Err(format!("placement {p}, tag {t}: {n}")),
            })
            .collect::<Result<_, _>>()?;
        let lidar = Geometry::Station.lidar();
        let clouds: Vec<crate::lidar::PointCloud> = (0..5)
            .map(|k| lidar.simulate(&scene, seed * 10 + k).cloud)
            .collect();
        let boards: Vec<[f64; 2]> = crate::lidar::detect_boards(
            &crate::lidar::PointCloud::merge(&clouds),
            &crate::lidar::LidarConfig::default(),
            None,
        )
        .map_err(|e| format!("placement {p}: {e}"))?
        .iter()
        .map(|d| [d.x_m, d.y_m])
        .collect();
        let a = crate::calib::associate::by_distances(&radar, &boards, ASSOCIATION_TOLERANCE_M)
            .map_err(|e| format!("placement {p}: {e}"))?;
        Ok(a.matches
            .iter()
            .map(|m| crate::calib::Pair {
                radar: radar[m.tag],
                lidar: boards[m.board],
            })
            .collect())
    }
}
